"""The ``swarm`` command: a thin typer layer over the launch, logs and analysis packages."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
import zenoh
from rich.console import Console
from rich.table import Table

from swarm import __version__
from swarm.analysis.check import analyze, convergence_line, surprise_lines
from swarm.bus.session import BusConfig, open_session
from swarm.errors import LaunchError, SwarmError
from swarm.launch.supervisor import (
    Parts,
    Placement,
    Supervisor,
    format_robot_range,
    make_spec,
    parse_robot_range,
    port_is_free,
    run_swarm,
)
from swarm.logs.runlog import read_run
from swarm.protocol import keys
from swarm.protocol.faults import FaultPlan, load_plan, parse_duration_s, plan_from_dict
from swarm.protocol.messages import readable
from swarm.protocol.scenario import BUILTIN, Scenario, load_scenario
from swarm.sweep import DIVERGED_M, Cell, run_sweep, summarize

app = typer.Typer(
    help="Distributed cooperative hunting (Yamaguchi 2003) over Eclipse Zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
console = Console()
err = Console(stderr=True)


def _fail(message: str, code: int = 2) -> typer.Exit:
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def _version(value: bool) -> None:
    if value:
        console.print(f"swarm {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Distributed cooperative hunting (Yamaguchi 2003) over Eclipse Zenoh."""


def fault_flags_plan(
    drop: float | None, delay: str | None, jitter: str | None, on: str, seed: int | None
) -> FaultPlan:
    """The plan the short flags describe: one rule on ``on``."""
    rule: dict[str, object] = {"on": on}
    if drop is not None:
        rule["drop"] = drop
    if delay is not None:
        rule["delay_ms"] = parse_duration_s(delay) * 1e3
    if jitter is not None:
        rule["jitter_ms"] = parse_duration_s(jitter) * 1e3
    data: dict[str, object] = {"rules": [rule]} if len(rule) > 1 else {}
    if seed is not None:
        data["seed"] = seed
    return plan_from_dict(data, "command line")


def check_foxglove_port(port: int) -> None:
    if port and not port_is_free(port):
        raise LaunchError(
            f"--foxglove-port {port}: already in use on 127.0.0.1; "
            "pick another (0 takes any free port)"
        )


def _live_view(
    scenario: Scenario, run: str, quiet: bool, foxglove_port: int | None
) -> tuple[Callable[[Supervisor], None], Callable[[], None]]:
    """The run's live views, started once the supervisor's session is up. Returns the
    per-poll hook for run_swarm and a function that stops what it started."""
    from swarm.views.live_views import LiveViews

    views: list[LiveViews] = []

    def tick(supervisor: Supervisor) -> None:
        if not views:
            if supervisor.session is None or supervisor.watch is None:
                return
            views.append(
                LiveViews(
                    console,
                    supervisor.session,
                    supervisor.watch,
                    scenario,
                    run,
                    quiet=quiet,
                    foxglove_port=foxglove_port,
                )
            )
        views[0].tick(world_done=supervisor.world_done() is not None)

    def stop() -> None:
        for view in views:
            view.stop()

    return tick, stop


@app.command()
def up(
    n: Annotated[
        int | None, typer.Option("-n", help="Number of robots (default: the scenario's own).")
    ] = None,
    scenario: Annotated[
        str | None, typer.Option("--scenario", "-s", help="Built-in name or TOML file [fig7].")
    ] = None,
    record: Annotated[Path | None, typer.Option(help="Where to write the MCAP log.")] = None,
    duration: Annotated[float | None, typer.Option(help="Simulated seconds.")] = None,
    seed: Annotated[
        int | None,
        typer.Option(help="Seed of every fault decision (default: the plan's, or 0)."),
    ] = None,
    faults: Annotated[
        Path | None, typer.Option(help="Fault plan TOML (rules, partitions, events).")
    ] = None,
    drop: Annotated[
        float | None, typer.Option(help="Drop probability on --on traffic.", min=0.0, max=1.0)
    ] = None,
    delay: Annotated[str | None, typer.Option(help="Delay on --on traffic, e.g. 50ms.")] = None,
    jitter: Annotated[str | None, typer.Option(help="Delay jitter, e.g. 10ms.")] = None,
    on: Annotated[
        str, typer.Option(help="Keys --drop/--delay act on, relative to the run.")
    ] = "robot/**",
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Integrate on the wall clock, not in lockstep.")
    ] = False,
    restart: Annotated[
        str, typer.Option(help="Restart crashed robots and recorder: never or on-failure.")
    ] = "never",
    topology: Annotated[
        str,
        typer.Option(
            help="On one host: mesh (every process a peer), router (clients of a local "
            "router; less memory for many robots) or auto (router from 48 robots)."
        ),
    ] = "auto",
    foxglove: Annotated[
        bool, typer.Option("--foxglove", help="Serve the live scene to Foxglove (WebSocket).")
    ] = False,
    foxglove_port: Annotated[
        int, typer.Option(help="Port of the Foxglove WebSocket server on 127.0.0.1 (0: any).")
    ] = 8765,
    runs_dir: Annotated[Path, typer.Option(help="Where run folders go.")] = Path("runs"),
    run_id: Annotated[str | None, typer.Option(help="Run id (default: generated).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No dashboard.")] = False,
    robots: Annotated[
        str | None,
        typer.Option(
            help="Split over hosts: run only these robots here, e.g. 5-8 or 1,3.",
            rich_help_panel="Several hosts",
        ),
    ] = None,
    world: Annotated[
        bool, typer.Option("--world", help="Run the world here.", rich_help_panel="Several hosts")
    ] = False,
    recorder: Annotated[
        bool,
        typer.Option("--recorder", help="Run the recorder here.", rich_help_panel="Several hosts"),
    ] = False,
    router: Annotated[
        bool,
        typer.Option(
            "--router",
            help="Run a Zenoh router here (on --listen).",
            rich_help_panel="Several hosts",
        ),
    ] = False,
    connect: Annotated[
        list[str],
        typer.Option(
            help="Router endpoint this host's processes dial, e.g. tcp/10.0.0.1:7447.",
            rich_help_panel="Several hosts",
        ),
    ] = [],  # noqa: B006
    listen: Annotated[
        list[str],
        typer.Option(
            help="Where this host's router listens, e.g. tcp/0.0.0.0:7447.",
            rich_help_panel="Several hosts",
        ),
    ] = [],  # noqa: B006
    router_config: Annotated[
        Path | None,
        typer.Option(
            help="Zenoh config of the router (auth, access control; see deploy/).",
            rich_help_panel="Several hosts",
        ),
    ] = None,
    credentials: Annotated[
        Path | None,
        typer.Option(
            help="user:password file: each process signs in as its role.",
            rich_help_panel="Several hosts",
        ),
    ] = None,
    tls: Annotated[
        Path | None,
        typer.Option(
            help="Folder with ca.pem and ROLE.pem/.key (mutual TLS).",
            rich_help_panel="Several hosts",
        ),
    ] = None,
    inventory: Annotated[
        Path | None,
        typer.Option(
            help="Host inventory TOML: which parts run where (see deploy/).",
            rich_help_panel="Several hosts",
        ),
    ] = None,
    host: Annotated[
        str | None,
        typer.Option(help="This host's name in --inventory.", rich_help_panel="Several hosts"),
    ] = None,
) -> None:
    """Start the world, the recorder and one process per robot; run the scenario to its end.

    Split over hosts, each host runs its share (--robots, --world, --recorder, --router, or
    its entry in --inventory) and every process dials the router (--connect)."""
    try:
        placement: Placement | None = None
        record_log = True
        if inventory is not None:
            from swarm.launch.inventory import load_inventory

            hosts = load_inventory(inventory, n)
            if host is None:
                raise LaunchError(f"--inventory needs --host NAME (one of {hosts.hosts()})")
            placement = hosts.placement(host)
            scenario = scenario or hosts.scenario
            run_id = run_id or hosts.run
            record_log = hosts.records
        chosen = load_scenario(scenario or "fig7")
        if n is not None:
            chosen = chosen.with_n(n)
        if duration is not None:
            chosen = chosen.with_duration(duration)
        if faults is not None:
            chosen = chosen.with_faults(load_plan(faults), str(faults))
        chosen = chosen.with_faults(fault_flags_plan(drop, delay, jitter, on, seed))
        if placement is None and (robots or world or recorder or router or connect):
            placement = Placement(
                parts=Parts(
                    robots=parse_robot_range(robots, chosen.n) if robots else (),
                    world=world,
                    recorder=recorder,
                    router=router,
                ),
                connect=tuple(connect),
                router_listen=tuple(listen),
                router_config=str(router_config) if router_config else None,
                credentials_file=str(credentials) if credentials else None,
                tls_dir=str(tls) if tls else None,
            )
        elif placement is None and (credentials or tls or listen or router_config):
            raise LaunchError(
                "--credentials, --tls, --listen and --router-config are for a run split over "
                "hosts (with --connect or --router); on one host the bus stays on loopback"
            )
        spec = make_spec(
            chosen,
            record,
            runs_dir,
            run_id,
            realtime=realtime,
            restart=restart,
            record_log=record_log,
            placement=placement,
            topology=topology,
        )
        if foxglove:
            check_foxglove_port(foxglove_port)
    except (SwarmError, ValueError) as exc:
        raise _fail(str(exc)) from None
    if not quiet:
        mode = "real time" if realtime else "lockstep"
        here = spec.here
        console.print(
            f"run [bold]{spec.run}[/]: {chosen.name}, n={chosen.n}, "
            f"{chosen.duration_s:g} s simulated ({mode}), {len(here.roles())} processes"
            + (f" here ({here.describe()})" if spec.distributed else "")
        )
        bus = spec.bus()
        shown = ", ".join(bus.connect) if spec.distributed else spec.listen_endpoint
        console.print(f"bus {shown}", highlight=False)
    monitor, stop_views = _live_view(chosen, spec.run, quiet, foxglove_port if foxglove else None)
    try:
        result = run_swarm(spec, monitor=monitor)
    finally:
        stop_views()
    for line in result.restarts:
        err.print(f"note: {line}", highlight=False)
    if result.failures:
        for line in result.failures:
            err.print(f"[bold red]error:[/] {line}", highlight=False, soft_wrap=True)
        raise typer.Exit(1)
    factor = result.sim_s / result.wall_s if result.wall_s > 0 else 0.0
    console.print(
        f"wall time {result.wall_s:.2f} s for {result.sim_s:.2f} s simulated "
        f"({factor:.2f}x real time)"
    )
    if result.record_paths:
        console.print(f"recorded to {', '.join(map(str, result.record_paths))}")
    if result.interrupted:
        err.print("interrupted: children stopped, log finished")
        raise typer.Exit(130)
    if not result.completed:
        raise typer.Exit(1)


@app.command("router")
def router_cmd(
    listen: Annotated[
        list[str], typer.Option(help="Endpoint to listen on, e.g. tcp/0.0.0.0:7447.")
    ] = [],  # noqa: B006
    connect: Annotated[list[str], typer.Option(help="Other routers to link to.")] = [],  # noqa: B006
    zenoh_config: Annotated[
        Path | None, typer.Option(help="Zenoh config file (auth, access control; see deploy/).")
    ] = None,
    run: Annotated[
        str | None, typer.Option(help="A label for process listings: it serves any run.")
    ] = None,
) -> None:
    """A Zenoh router (from the Python binding) for a swarm split over hosts; Ctrl-C stops it.

    Without --listen: the config file's endpoints, or tcp/127.0.0.1:7447."""
    from swarm.bus.process import setup_logging, stop_event
    from swarm.bus.router import router_config, serve

    config = router_config(
        tuple(listen), tuple(connect), str(zenoh_config) if zenoh_config else None
    )
    try:
        serve(config, stop_event(), setup_logging("router"))
    except SwarmError as exc:
        raise _fail(str(exc)) from None


@app.command()
def scenarios(
    show: Annotated[str | None, typer.Option(help="Print this scenario as TOML.")] = None,
) -> None:
    """List the built-in scenarios (or print one as a TOML file to start from)."""
    if show is not None:
        try:
            console.print(load_scenario(show).to_toml(), markup=False, highlight=False)
        except SwarmError as exc:
            raise _fail(str(exc)) from None
        return
    table = Table("name", "n", "heading", "formation", "TARGET", "obstacles", "description")
    for s in BUILTIN.values():
        target = f"({s.target.x:g}, {s.target.y:g})"
        if s.target.vx_mps or s.target.vy_mps:
            target += f" v=({s.target.vx_mps:g}, {s.target.vy_mps:g})"
        table.add_row(
            s.name,
            str(s.n),
            s.control.heading,
            s.control.formation,
            target,
            str(len(s.obstacles)),
            s.description,
        )
    console.print(table)


@app.command("analyze")
def analyze_cmd(
    paths: Annotated[
        list[Path], typer.Argument(help="The run's MCAP file (or its parts, in order).")
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable report.")] = False,
    markdown: Annotated[bool, typer.Option("--markdown", help="The report as Markdown.")] = False,
) -> None:
    """Check a recorded run against the paper: final formation, eq. (20), collisions."""
    try:
        report = analyze(read_run(paths))
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    if as_json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
        return
    if markdown:
        sys.stdout.write(_markdown_report(report))
        return
    _print_report(report)


def _summary_lines(report: dict[str, Any]) -> list[str]:
    predicted, paper = report["predicted"], report.get("paper")
    lines = [
        f"error against eq. (20): {predicted['max_error_m']} m",
        convergence_line(report),
        f"min pair distance: {report['min_pair_distance_m']} m "
        f"(R{report['min_pair']['robots'][0]}-R{report['min_pair']['robots'][1]} "
        f"at {report['min_pair']['t_s']} s)",
        f"missed (held) commands: {report['missed_commands']}",
    ]
    if isinstance(paper, dict):
        lines.insert(
            1,
            f"error against the paper (eq. 27): {paper['max_error_m']} m raw, "
            f"{paper['max_error_rotated_m']} m after rotating "
            f"{paper['rotation_deg']} deg about TARGET",
        )
    if report.get("cannot_converge"):
        lines.append(f"det M^ near zero (cannot converge): {', '.join(report['cannot_converge'])}")
    if "min_obstacle_distance_m" in report:
        lines.append(
            f"min obstacle distance: {report['min_obstacle_distance_m']} m "
            f"at {report['min_obstacle_t_s']} s"
        )
    if "moving_target" in report:
        moving = report["moving_target"]
        lines.append(
            f"chasing a moving TARGET: troop offset {moving['troop_offset_m']} m = the arc's "
            f"static offset {moving['static_offset_m']} m (eq. 20) + a lag of "
            f"{moving['lag_m']} m ({moving['lag_per_speed_s']} s x its speed behind it)"
        )
    if report.get("faults_injected"):
        lines.append(f"faults injected: {report['faults_injected']}")
    if report.get("truncated"):
        lines.append("log truncated (its writer was killed): read up to the cut")
    return lines + surprise_lines(report)


def _markdown_report(report: dict[str, Any]) -> str:
    paper = report.get("paper")
    head = ["robot", "final x, y (m)", "eq. (20) x, y (m)", "d x, y (static)"]
    if isinstance(paper, dict):
        head.append("paper x, y (m)")
    rows = [
        f"## {report['scenario']}, run {report['run']}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, pos in report["final"]["relative_positions"].items():
        cells = [
            name,
            _pair(pos),
            _pair(report["predicted"]["relative_positions"][name]),
            _pair(report["final"]["formation_vectors"][name]),
        ]
        if isinstance(paper, dict):
            cells.append(_pair(paper["relative_positions"][name]))
        rows.append("| " + " | ".join(cells) + " |")
    rows.append("")
    rows += [f"- {line}" for line in _summary_lines(report)]
    return "\n".join(rows) + "\n"


def _print_report(report: dict[str, Any]) -> None:
    final = report["final"]
    predicted = report["predicted"]
    assert isinstance(final, dict) and isinstance(predicted, dict)
    paper = report.get("paper")
    table = Table(
        "robot",
        "final x, y (m)",
        "eq. (20) x, y (m)",
        "d x, y (static)",
        *(["paper x, y (m)"] if isinstance(paper, dict) else []),
        title=f"{report['scenario']} run {report['run']}: relative to TARGET",
    )
    for name, pos in final["relative_positions"].items():
        row = [
            name,
            _pair(pos),
            _pair(predicted["relative_positions"][name]),
            _pair(final["formation_vectors"][name]),
        ]
        if isinstance(paper, dict):
            row.append(_pair(paper["relative_positions"][name]))
        table.add_row(*row)
    console.print(table)
    for line in _summary_lines(report):
        console.print(line, highlight=False)


def _pair(value: object) -> str:
    assert isinstance(value, list)
    return f"{value[0]:+.3f}, {value[1]:+.3f}"


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise _fail(f"{what} {text!r}: expected comma-separated numbers") from None


@app.command()
def sweep(
    scenario: Annotated[str, typer.Option("--scenario", "-s")] = "fig7",
    drops: Annotated[
        str, typer.Option("--drop", help="Drop probabilities, comma-separated.")
    ] = "0,0.2,0.4,0.6",
    delays: Annotated[
        str, typer.Option("--delay", help="Delays in ms, comma-separated.")
    ] = "0,50,100,150",
    seeds: Annotated[str, typer.Option(help="Seeds, comma-separated.")] = "1,2",
    on: Annotated[str, typer.Option(help="Keys the faults act on.")] = "robot/**",
    duration: Annotated[float | None, typer.Option(help="Simulated seconds per run.")] = None,
    runs_dir: Annotated[Path, typer.Option(help="Where run folders go.")] = Path("runs/sweep"),
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Run a grid of drop rate x delay across seeds; print the outcome of each setting."""
    seed_list = [int(v) for v in _floats(seeds, "--seeds")]

    def progress(cell: Cell) -> None:
        if not as_json:
            state = "failed" if cell.failed else ("converged" if cell.converged else "no")
            err.print(
                f"drop {cell.drop:g} delay {cell.delay_ms:g} ms seed {cell.seed}: {state}, "
                f"error {cell.error_m} m, closest pair {cell.min_pair_m} m",
                highlight=False,
            )

    try:
        cells = run_sweep(
            scenario,
            _floats(drops, "--drop"),
            _floats(delays, "--delay"),
            seed_list,
            on=on,
            duration_s=duration,
            workdir=runs_dir,
            on_cell=progress,
        )
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    rows = summarize(cells)
    if as_json:
        sys.stdout.write(json.dumps(rows, indent=2) + "\n")
        return
    table = Table(
        "drop",
        "delay each way (ms)",
        "converged",
        "diverged",
        "mean error (m)",
        "worst error (m)",
        "closest pair (m)",
        title=f"{scenario}: outcome against loss and delay on {on} "
        "(error after the best rotation about TARGET)",
    )

    def error(value: float | None) -> str:
        return "-" if value is None else (f"{value:.4f}" if value <= DIVERGED_M else "diverged")

    for row in rows:
        table.add_row(
            f"{row['drop']:g}",
            f"{row['delay_ms']:g}",
            f"{row['converged']}/{row['runs']}",
            f"{row['diverged']}/{row['runs']}",
            error(row["mean_error_m"]),
            error(row["max_error_m"]),
            str(row["min_pair_m"]),
        )
    console.print(table)


@app.command()
def bench(
    sizes: Annotated[str, typer.Option(help="Robot counts, comma-separated.")] = "8,16,32,64",
    sim_s: Annotated[float, typer.Option(help="Simulated seconds per lockstep run.")] = 3.0,
    realtime_s: Annotated[float, typer.Option(help="Seconds of the real-time run.")] = 10.0,
    recorder_messages: Annotated[
        int, typer.Option(help="Messages for the recorder alone.")
    ] = 100_000,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Measure the runtime on this machine: Zenoh round trip, lockstep steps/s by n, real-time
    latency, recorder throughput, memory per robot."""
    from swarm.bench.measure import run_bench

    n_list = [int(v) for v in _floats(sizes, "--sizes")]
    result = run_bench(
        n_list,
        sim_s,
        realtime_s,
        recorder_messages,
        report=None if as_json else lambda line: err.print(line),
    )
    if as_json:
        sys.stdout.write(json.dumps(result, indent=2) + "\n")
        return
    rtt = result["round_trip_ms"]
    console.print(
        f"{result['cpu_count']} CPUs; zenoh round trip p50 {rtt['p50']} ms, "
        f"p99 {rtt['p99']} ms ({rtt['payload_bytes']} B)"
    )
    table = Table(
        "n", "topology", "recorder", "steps/s", "ms/step", "x round trip", "ms/step/robot",
        "robot RSS (MB)", "not recorded", "CPU ms/step: world, robots, recorder, router",
    )  # fmt: skip
    for row in [*result["lockstep"], *result["other_topology"]]:
        cpu = row["cpu_ms_per_step"] or {}
        table.add_row(
            str(row["n"]),
            row["topology"],
            "on" if row["recorder"] else "off",
            f"{row['steps_per_s']:.0f}",
            f"{row['ms_per_step']:.3f}",
            f"{row['ms_per_step_over_round_trip']:.1f}",
            f"{row['ms_per_step_per_robot']:.4f}",
            str(row["robot_rss_mb_max"]),
            "-" if row["recorder_lost"] is None else str(row["recorder_lost"]),
            ", ".join(f"{cpu.get(k, 0):.2f}" for k in ("world", "robots", "recorder", "router")),
        )
    console.print(table)
    rt = result["realtime"]
    console.print(
        f"real time n={rt['n']} at {rt['rate_hz']} Hz: obs->cmd latency "
        f"{rt['obs_to_cmd_latency_ms']} ms, missed {rt['missed_periods']} of "
        f"{rt['periods']} periods ({rt['missed_share']:.3%})"
    )
    rec = result["recorder"]
    console.print(
        f"recorder alone: {rec['record_rate_per_cpu_s']} messages recorded per CPU second, "
        f"{rec['lost']} lost of {rec['published']} (in world steps of "
        f"{rec['robots_per_step']} robots)"
    )


ViewerCredentials = Annotated[
    Path | None, typer.Option("--credentials", help="user:password file: sign in as viewer.")
]
ViewerTls = Annotated[
    Path | None, typer.Option("--tls", help="Folder with ca.pem and viewer.pem/.key.")
]


def _bus_session(
    connect: list[str], credentials: Path | None = None, tls: Path | None = None
) -> zenoh.Session:
    if not connect:
        raise _fail("give the bus to join with --connect tcp/HOST:PORT (swarm up prints it)")
    config = BusConfig(
        connect=tuple(connect),
        must_connect=True,
        credentials_file=str(credentials) if credentials else None,
        tls_dir=str(tls) if tls else None,
        identity="viewer",
    )
    try:
        return open_session(config)
    except SwarmError as exc:
        if config.secured:
            raise _fail(str(exc)) from None
        raise _fail(
            f"cannot reach the bus at {', '.join(connect)}: is a swarm running there "
            "(swarm up prints its bus endpoint)?"
        ) from None


@app.command("ls")
def list_runs(
    connect: Annotated[
        list[str], typer.Option(help="Endpoint of the bus, e.g. tcp/127.0.0.1:7447.")
    ] = [],  # noqa: B006
    wait_s: Annotated[float, typer.Option(help="How long to listen for tokens.")] = 1.0,
    run: Annotated[
        str | None, typer.Option(help="Only this run (an error if it is not up).")
    ] = None,
    credentials: ViewerCredentials = None,
    tls: ViewerTls = None,
) -> None:
    """Running swarms on the bus and their parts, from their liveliness tokens."""
    session = _bus_session(connect, credentials, tls)
    try:
        time.sleep(wait_s)  # let the links come up before asking
        runs: dict[str, list[str]] = {}
        for reply in session.liveliness().get(f"{keys.ROOT}/*/alive/**"):
            if reply.ok is None:
                continue
            key = str(reply.ok.key_expr)
            role = keys.role_of_alive_key(key)
            if role:
                runs.setdefault(key.split("/")[1], []).append(role)
    finally:
        session.close()
    if run is not None:
        if run not in runs:
            up = ", ".join(sorted(runs)) or "none"
            raise _fail(f"no run {run!r} on this bus (runs up: {up})")
        runs = {run: runs[run]}
    if not runs:
        console.print("no running swarm on this bus")
        return
    table = Table("run", "world", "recorder", "robots")
    for run, roles in sorted(runs.items()):
        robots = sorted(int(r.split("/")[1]) for r in roles if r.startswith("robot/"))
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
    connect: Annotated[
        list[str], typer.Option(help="Endpoint of the bus, e.g. tcp/127.0.0.1:7447.")
    ] = [],  # noqa: B006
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
    from swarm.protocol.scenario import scenario_from_toml
    from swarm.views.live_views import LiveViews

    try:
        keys.check_run_id(run)
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    try:
        if foxglove:
            check_foxglove_port(foxglove_port)
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    session = _bus_session(connect, credentials, tls)
    views: LiveViews | None = None
    try:
        text = query_scenario_toml(session, run)
        if text is None:
            raise _fail(f"no run {run!r} on this bus serves its scenario (is its world up?)")
        try:
            chosen = scenario_from_toml(text, f"run {run}")
        except SwarmError as exc:
            raise _fail(str(exc)) from None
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
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError:
        raise _fail(f"{key!r} is not a valid key expression") from None
    state_only = key.endswith("/world/state")
    listened = key.removesuffix("state") + "step" if state_only else key
    session = _bus_session(connect, credentials, tls)
    subscriber = session.declare_subscriber(listened, zenoh.handlers.FifoChannel(1024))
    seen = 0
    try:
        while count == 0 or seen < count:
            sample = subscriber.recv()
            shown_key, body = str(sample.key_expr), readable(sample.payload.to_bytes())
            if state_only:
                if not isinstance(body, dict) or "state" not in body:
                    continue
                shown_key, body = shown_key.removesuffix("step") + "state", body["state"]
            sys.stdout.write(json.dumps({"key": shown_key, "message": body}, default=str) + "\n")
            sys.stdout.flush()
            seen += 1
    except KeyboardInterrupt:
        pass
    finally:
        session.close()


formation_app = typer.Typer(
    help="Formation vectors for a wanted shape (eq. 23).", no_args_is_help=True
)
app.add_typer(formation_app, name="formation")


@formation_app.command("design")
def formation_design(
    shape: Annotated[
        str,
        typer.Argument(
            help="line, arc, triangle, circle, or a file of "
            "relative positions (CSV x,y or TOML positions)."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Scenario TOML to write.")],
    n: Annotated[int, typer.Option("-n", help="Robots (built-in shapes).")] = 8,
    size: Annotated[
        float | None,
        typer.Option(
            help="The shape's size in m (radius, length or side; default keeps 0.4 m clearance)."
        ),
    ] = None,
    base: Annotated[
        str, typer.Option(help="Scenario to take TARGET, gains and start from.")
    ] = "fig7",
    name: Annotated[str | None, typer.Option(help="Name of the new scenario.")] = None,
) -> None:
    """Compute fixed formation vectors for SHAPE, write a scenario using them, and print
    where eq. (24) places the troop relative to TARGET."""
    from swarm.analysis.formation import (
        SHAPE_SIZE_PARAMETER,
        builtin_shape,
        design_scenario,
        load_shape_file,
    )

    try:
        if shape in SHAPE_SIZE_PARAMETER:
            sizes = {SHAPE_SIZE_PARAMETER[shape]: size} if size is not None else {}
            wanted = builtin_shape(shape, n, **sizes)
        else:
            wanted = load_shape_file(shape)
        scenario, predicted = design_scenario(
            wanted, load_scenario(base), name or f"{Path(shape).stem}-{len(wanted)}"
        )
        out.write_text(scenario.to_toml(), encoding="utf-8")
    except (SwarmError, OSError) as exc:
        raise _fail(str(exc)) from None
    table = Table(
        "robot",
        "wanted x, y (m)",
        "eq. (24) x, y (m)",
        "d x, y (static)",
        title=f"{scenario.name}: troop placement relative to TARGET",
    )
    for i, (w, p, d) in enumerate(
        zip(wanted, predicted, scenario.control.fixed_formation_vectors, strict=True)
    ):
        table.add_row(
            f"R{i + 1}",
            f"{w[0]:+.3f}, {w[1]:+.3f}",
            f"{p[0]:+.3f}, {p[1]:+.3f}",
            f"{d[0]:+.3f}, {d[1]:+.3f}",
        )
    console.print(table)
    console.print(f"wrote {out}; run it with: swarm up --scenario {out}")


@app.command()
def plot(
    paths: Annotated[list[Path], typer.Argument(help="The run's MCAP file (or its parts).")],
    out_dir: Annotated[
        Path, typer.Option("--out-dir", "-o", help="Folder for the figures.")
    ] = Path("."),
    formats: Annotated[str, typer.Option(help="Comma-separated: png, svg.")] = "png,svg",
) -> None:
    """Draw the run like the paper's figures: trajectories, final formation, time series."""
    from swarm.analysis.plot import plot_run

    try:
        written = plot_run(read_run(paths), out_dir, tuple(f for f in formats.split(",") if f))
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    for path in written:
        console.print(f"wrote {path}")


@app.command()
def export(
    paths: Annotated[list[Path], typer.Argument(help="The run's MCAP file (or its parts).")],
    foxglove: Annotated[
        Path,
        typer.Option(
            "--foxglove", help="MCAP file to write, every channel as JSON with a JSON schema."
        ),
    ],
) -> None:
    """Rewrite a run for Foxglove, which decodes JSON but not msgpack."""
    from swarm.foxglove.export import export_foxglove

    try:
        counts = export_foxglove(paths, foxglove)
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    console.print(f"wrote {foxglove}: {sum(counts.values())} messages on {len(counts)} channels")


@app.command()
def info(path: Annotated[Path, typer.Argument(help="An MCAP file.")]) -> None:
    """What an MCAP holds: scenario, run, duration, channels and message counts."""
    from swarm.logs.info import run_info

    try:
        about = run_info(path)
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    console.print_json(json.dumps(about, default=str))


deploy_app = typer.Typer(
    help="Security profiles for a swarm split over hosts: router config and secrets.",
    no_args_is_help=True,
)
app.add_typer(deploy_app, name="deploy")

_N_HELP = "Robots the access control allows (robot1..robotN)."


def _print_profile(written: list[Path], how: str) -> None:
    for path in written:
        console.print(f"wrote {path}", highlight=False)
    console.print(how, highlight=False, soft_wrap=True)


_INSTALLED_HELP = "Where the folder will live on the router host [--out]."


@deploy_app.command("usrpwd")
def deploy_usrpwd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write.")],
    n: Annotated[int, typer.Option("-n", help=_N_HELP, min=1)] = 8,
    listen: Annotated[list[str], typer.Option(help="Router endpoints [tcp/0.0.0.0:7447].")] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(help=_INSTALLED_HELP)] = None,
) -> None:
    """User-password sign-in (one random password per process identity) and access control."""
    from swarm.launch.deploy import write_usrpwd_profile

    written = write_usrpwd_profile(out, n, listen or ["tcp/0.0.0.0:7447"], installed_at)
    _print_profile(
        written,
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --credentials {out}/credentials (copy each host only its own lines)",
    )


@deploy_app.command("mtls")
def deploy_mtls(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write.")],
    router_name: Annotated[
        list[str],
        typer.Option(help="Address or DNS name clients dial the router by (repeatable)."),
    ],
    n: Annotated[int, typer.Option("-n", help=_N_HELP, min=1)] = 8,
    listen: Annotated[list[str], typer.Option(help="Router endpoints [tls/0.0.0.0:7447].")] = [],  # noqa: B006
    installed_at: Annotated[Path | None, typer.Option(help=_INSTALLED_HELP)] = None,
) -> None:
    """Mutual TLS: a CA, a certificate per process identity and the router, access control."""
    from swarm.launch.deploy import write_mtls_profile

    try:
        written = write_mtls_profile(
            out, n, listen or ["tls/0.0.0.0:7447"], router_name, installed_at
        )
    except SwarmError as exc:
        raise _fail(str(exc)) from None
    _print_profile(
        written,
        f"router: swarm up --router --router-config {out}/router.json5 ...; every host: "
        f"swarm up ... --connect tls/ROUTER:7447 --tls {out}/tls (copy each host only "
        "ca.pem and its own identities' .pem/.key; keep ca.key offline)",
    )
