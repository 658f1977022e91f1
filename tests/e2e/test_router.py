"""``swarm router`` as its own process, a run of clients on it, and the router killed and
restarted mid-run: the clients redial within a second and the run carries on."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from swarm.cli import app
from swarm.launch.spec import free_tcp_port
from swarm.logs.gaps import count, format_ranges, without
from swarm.logs.mcapfile import McapRecords
from swarm.logs.runlog import read_run
from swarm.protocol.messages import decode_world_event, decode_world_state
from swarm.protocol.scenario import load_scenario
from tests.e2e.helpers import RUNNER, analyze_json, swarm_up_process

UNDER_WAY_BYTES = 200_000
"""Recorded this much, a run of 4 robots is a few simulated seconds in."""


def start_router(endpoint: str, run_id: str, log: Path) -> subprocess.Popen[bytes]:
    with log.open("ab") as out:
        return subprocess.Popen(
            [sys.executable, "-c", "from swarm.cli import app; app()", "router",
             "--listen", endpoint, "--run", run_id],
            stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip


def kill(process: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def _up_through_a_router_restart(
    tmp_path: Path, run_id: str, *args: str, down_s: float = 3.0, n: int = 4
) -> tuple[subprocess.Popen[str], str, Path]:
    """``swarm up`` of n robots for 12 s on a router killed once the run is under way and
    started again ``down_s`` later; returns the finished ``swarm up``, its stderr and the
    recording."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    routers = [start_router(endpoint, run_id, tmp_path / "router.log")]
    up = swarm_up_process(
        tmp_path, run_id, "-n", str(n), "--duration", "12", "--world", "--recorder",
        "--robots", "all", "--connect", endpoint, *args,
    )  # fmt: skip
    record = tmp_path / f"{run_id}.mcap"
    try:
        deadline = time.monotonic() + 60
        while not (record.exists() and record.stat().st_size > UNDER_WAY_BYTES):
            assert time.monotonic() < deadline and up.poll() is None, up.communicate()
            time.sleep(0.1)
        kill(routers[0])
        time.sleep(down_s)
        routers.append(start_router(endpoint, run_id, tmp_path / "router.log"))
        out, errors = up.communicate(timeout=120)
    finally:
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGKILL)
            up.wait()
        for router in routers:
            kill(router)
    print(out, errors)
    return up, errors, record


def test_a_run_carries_on_through_a_router_restart(tmp_path: Path, run_id: str) -> None:
    up, errors, record = _up_through_a_router_restart(tmp_path, run_id, down_s=1.0, n=8)
    assert up.returncode == 0, errors
    log = read_run([record])
    kinds = [e.kind for e in log.events]
    assert kinds[-1] == "finished" and log.t_s[-1] == 12.0
    resumed = [e for e in log.events if e.kind == "resumed"]
    assert resumed, kinds  # the world held the simulation while the bus was gone ...
    held_s = float(resumed[0].detail.split()[3])
    assert held_s < 3.0, resumed[0].detail  # ... and went on once the clients redialled


def _recorded(record: Path) -> tuple[list[int], list[int]]:
    """The step of every recorded ``world/state`` and the seq of every ``world/event``, in
    file order."""
    steps, seqs = [], []
    for topic, message in McapRecords(record).messages():
        if topic == "/world/state":
            steps.append(decode_world_state(message.data).step)
        elif topic == "/world/event":
            seqs.append(decode_world_event(message.data).seq)
    return steps, seqs


STEPS = load_scenario("fig7").with_duration(12).steps


def test_a_router_down_for_3_s_loses_no_step_of_the_recording(tmp_path: Path, run_id: str) -> None:
    """Lockstep, the router killed mid-run and started again 3 s later: the run heals and the
    recording holds every step 0..N exactly once, and every event the world sent (what the
    bus lost, the recorder got again from the world)."""
    up, errors, record = _up_through_a_router_restart(tmp_path, run_id)
    steps, seqs = _recorded(record)
    missing = sorted(set(range(STEPS + 1)) - set(steps))
    print(f"{len(steps)} states recorded, missing steps {missing}; events {seqs}")
    assert up.returncode == 0, errors
    assert steps == list(range(STEPS + 1)), f"missing steps {missing}"
    assert seqs == list(range(1, len(seqs) + 1)), seqs
    assert analyze_json(record)["lost"] == {}


def test_steps_lost_for_good_are_named_and_fail_the_run(tmp_path: Path, run_id: str) -> None:
    """Real time (the world goes on while the bus is gone) and a world that keeps only its
    last 20 frames: the 3 s of frames the bus lost cannot all be had again. ``swarm up``
    names the steps missing from the recording and exits 1; ``swarm analyze`` names them."""
    up, errors, record = _up_through_a_router_restart(
        tmp_path, run_id, "--realtime", "--frame-cache", "20"
    )
    steps, _ = _recorded(record)
    assert steps == sorted(set(steps)), "every step recorded once, in order"
    missing = without([(0, STEPS)], steps)
    assert count(missing) > 100, missing  # 3 s at 200 steps/s, less the 20 kept
    assert len(missing) == 1 and missing[0][0] > 0, missing  # the outage's, not the start's
    said = " ".join(errors.split())
    assert up.returncode == 1, errors
    assert f"lacks what the bus lost: world/state steps {format_ranges(missing)}" in said, said
    report = analyze_json(record)
    assert report["lost"]["world/state"] == format_ranges(missing)
    result = RUNNER.invoke(app, ["analyze", str(record)])
    assert f"lost: world/state steps {format_ranges(missing)}" in " ".join(result.output.split())
