"""Commands on a live bus: ``ls`` (running swarms), ``view`` (attach the views), ``echo``."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from typing import Annotated

import typer
from rich.table import Table

from swarm.cli.common import Connect, ViewerCredentials, ViewerTls, bus_session, console, fail
from swarm.cli.run import check_foxglove_port

app = typer.Typer()


@app.command("ls")
def list_runs(
    connect: Connect = [],  # noqa: B006
    wait_s: Annotated[float, typer.Option(help="How long to listen for tokens.")] = 1.0,
    run: Annotated[
        str | None, typer.Option(help="Only this run (an error if it is not up).")
    ] = None,
    credentials: ViewerCredentials = None,
    tls: ViewerTls = None,
) -> None:
    """Running swarms on the bus and their parts, from their liveliness tokens."""
    from swarm.launch.supervisor import format_robot_range
    from swarm.protocol import keys

    session = bus_session(connect, credentials, tls)
    try:
        time.sleep(wait_s)  # let the links come up before asking
        runs: dict[str, list[str]] = {}
        for reply in session.liveliness().get(f"{keys.ROOT}/*/alive/**"):
            if reply.ok is None:
                continue
            key = str(reply.ok.key_expr)
            role, run_of_token = keys.role_of_alive_key(key), keys.run_of_key(key)
            if role and run_of_token:
                runs.setdefault(run_of_token, []).append(role)
    finally:
        session.close()
    if run is not None:
        if run not in runs:
            up = ", ".join(sorted(runs)) or "none"
            raise fail(f"no run {run!r} on this bus (runs up: {up})")
        runs = {run: runs[run]}
    if not runs:
        console.print("no running swarm on this bus")
        return
    table = Table("run", "world", "recorder", "robots")
    for run, roles in sorted(runs.items()):
        robots = sorted(i for i in map(keys.robot_id_of_role, roles) if i is not None)
        table.add_row(
            run,
            "up" if "world" in roles else "-",
            "up" if "recorder" in roles else "-",
            f"{len(robots)}: {format_robot_range(tuple(robots))}" if robots else "-",
        )
    console.print(table)


@app.command()
def view(
    run: Annotated[str, typer.Option(help="Run id to watch (swarm ls lists them).")],
    connect: Connect = [],  # noqa: B006
    foxglove: Annotated[
        bool, typer.Option("--foxglove", help="Serve the live scene to Foxglove (WebSocket).")
    ] = False,
    foxglove_port: Annotated[
        int, typer.Option(help="Port of the Foxglove WebSocket server on 127.0.0.1 (0: any).")
    ] = 8765,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No dashboard.")] = False,
    credentials: ViewerCredentials = None,
    tls: ViewerTls = None,
) -> None:
    """Attach the dashboard (and --foxglove's live scene) to a swarm started elsewhere; it
    ends with the run, or with Ctrl-C."""
    from swarm.bus.session import LivelinessWatch, query_scenario_toml
    from swarm.errors import SwarmError
    from swarm.protocol import keys
    from swarm.protocol.scenario import scenario_from_toml
    from swarm.views.live_views import LiveViews

    try:
        keys.check_run_id(run)
    except SwarmError as exc:
        raise fail(str(exc)) from None
    try:
        if foxglove:
            check_foxglove_port(foxglove_port)
    except SwarmError as exc:
        raise fail(str(exc)) from None
    session = bus_session(connect, credentials, tls)
    views: LiveViews | None = None
    try:
        text = query_scenario_toml(session, run)
        if text is None:
            raise fail(f"no run {run!r} on this bus serves its scenario (is its world up?)")
        try:
            chosen = scenario_from_toml(text, f"run {run}")
        except SwarmError as exc:
            raise fail(str(exc)) from None
        watch = LivelinessWatch(session, run)
        console.print(f"watching run [bold]{run}[/]: {chosen.name}, n={chosen.n}")
        views = LiveViews(
            console,
            session,
            watch,
            chosen,
            run,
            quiet=quiet,
            foxglove_port=foxglove_port if foxglove else None,
        )
        with contextlib.suppress(KeyboardInterrupt):
            while not views.finished:
                views.tick()
                time.sleep(0.02)
            views.tick(world_done=True)
        console.print(f"run {run} finished" if views.finished else "stopped watching")
    finally:
        if views is not None:
            views.stop()
        session.close()


@app.command()
def echo(
    key: Annotated[str, typer.Argument(help="Key expression, e.g. swarm/RUN/robot/3/cmd.")],
    connect: Annotated[list[str], typer.Option(help="Endpoint of the bus.")] = [],  # noqa: B006
    count: Annotated[int, typer.Option(help="Stop after this many messages (0: never).")] = 0,
    credentials: ViewerCredentials = None,
    tls: ViewerTls = None,
) -> None:
    """Print live messages on KEY, decoded from msgpack, one JSON line each.

    The ground truth travels inside the world's ``world/step`` frames: KEY ending in
    ``/world/state`` prints the state out of each frame."""
    import zenoh

    from swarm.errors import MessageError
    from swarm.protocol.messages import decode_world_step, readable

    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError:
        raise fail(f"{key!r} is not a valid key expression") from None
    state_only = key.endswith("/world/state")
    listened = key.removesuffix("state") + "step" if state_only else key
    session = bus_session(connect, credentials, tls)
    subscriber = session.declare_subscriber(listened, zenoh.handlers.FifoChannel(1024))
    seen = 0
    try:
        while count == 0 or seen < count:
            sample = subscriber.recv()
            shown_key, payload = str(sample.key_expr), sample.payload.to_bytes()
            if state_only:
                try:
                    payload = decode_world_step(payload).state
                except MessageError:
                    continue
                shown_key = shown_key.removesuffix("step") + "state"
            body = readable(payload)
            sys.stdout.write(json.dumps({"key": shown_key, "message": body}, default=str) + "\n")
            sys.stdout.flush()
            seen += 1
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
