"""The Zenoh edge of one robot: its own observations in, its commands (with telemetry) out."""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from robot_agent.controller import Controller, RobotConfig
from swarm.bus.args import ROBOT
from swarm.bus.node import Node, await_parts, run_node
from swarm.bus.process import RateLimitedLog, wait_until_stopped
from swarm.bus.session import LivelinessWatch, publisher
from swarm.errors import MessageError
from swarm.protocol import keys
from swarm.protocol.limits import MAX_OBSERVATION_BYTES
from swarm.protocol.messages import Command, Observation, decode_observation, first_seq
from swarm.protocol.scenario import load_scenario
from swarm.protocol.wire import prepare


class RobotAgent:
    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        robot_id: int,
        config: RobotConfig,
        log: logging.Logger,
        watchdog_s: float = 0.0,
        incarnation: int = 0,
    ) -> None:
        prepare(Observation, Command)
        self.controller = Controller(
            config, report=lambda line: log.error("%s", line), seq_base=first_seq(incarnation)
        )
        self.log = log
        self._bad_input = RateLimitedLog(log)
        self._lock = threading.Lock()
        self._last_fresh = time.monotonic()
        self._stopped_by_watchdog = False
        # With a watchdog the world runs on the wall clock: drop late messages, never queue them
        lossy = watchdog_s > 0
        self._cmd = publisher(session, keys.robot_cmd(run, robot_id), lossy=lossy)
        self._obs = session.declare_subscriber(keys.robot_obs(run, robot_id), self._on_obs)
        if watchdog_s > 0:
            threading.Thread(target=self._watchdog, args=(watchdog_s,), daemon=True).start()

    def _on_obs(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        with self._lock:
            try:
                if len(payload) > MAX_OBSERVATION_BYTES:
                    raise MessageError(f"{len(payload)} bytes > {MAX_OBSERVATION_BYTES}")
                obs = decode_observation(payload)
            except MessageError as exc:
                self.controller.rx_malformed += 1
                self._bad_input.warning(
                    f"ignored malformed observation #{self.controller.rx_malformed}: {exc}"
                )
                return
            far = self.controller.rx_far
            command = self.controller.step(obs)
            if self.controller.rx_far > far:
                self._bad_input.warning(
                    f"far observation #{self.controller.rx_far}: step {obs.step}, "
                    f"last used {self.controller.last_step}"
                )
            if command is None:
                return
            self._last_fresh = time.monotonic()
            self._stopped_by_watchdog = False
            self._send(command)

    def _send(self, command: Command) -> None:
        self._cmd.put(command.encode())

    def _watchdog(self, timeout_s: float) -> None:
        """With no fresh observation for ``timeout_s``, command zero wheel speed (once)."""
        while True:
            time.sleep(timeout_s / 4)
            with self._lock:
                quiet_s = time.monotonic() - self._last_fresh
                if quiet_s > timeout_s and not self._stopped_by_watchdog:
                    self._stopped_by_watchdog = True
                    self.log.warning(
                        "no fresh observation for %.2f s: stopping the wheels", quiet_s
                    )
                    self._send(self.controller.stop_command())


def _body(node: Node[RobotConfig]) -> int:
    args, session = node.args, node.session
    RobotAgent(
        session, args.run, args.id, node.prepared, node.log, args.watchdog_s, args.incarnation
    )
    watch = LivelinessWatch(session, args.run, only=args.await_roles)
    exit_code = await_parts(node, watch, args.await_roles, stopped_exit=0)
    watch.undeclare()  # only the start waits for the parts
    if exit_code is not None:
        return exit_code
    # Declared last: whoever sees this token can already reach our subscriber, and the
    # parts we awaited can already hear our publishers.
    token = session.liveliness().declare_token(keys.alive(args.run, keys.alive_robot(args.id)))
    wait_until_stopped(node.stop)
    token.undeclare()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_node(
        ROBOT,
        argv,
        identity=lambda args: keys.robot_identity(args.id),
        prepare=lambda args: RobotConfig.from_scenario(load_scenario(args.scenario), args.id),
        body=_body,
    )
