"""A host inventory: which parts of one run go on which host, and how they reach the router,
so that ``swarm up --inventory lab.toml --host beta`` is the whole command on each host.

    run = "lab-fig7"                 # every host uses this run id
    scenario = "fig7"
    connect = ["tcp/10.0.0.1:7447"]  # the router(s) every host's processes dial
    credentials = "secrets/credentials"   # optional: usrpwd (or tls = "secrets/tls")

    [hosts.alpha]
    parts = ["router", "world", "recorder"]
    listen = ["tcp/0.0.0.0:7447"]    # the router's listen endpoints
    connect = ["tcp/127.0.0.1:7447"] # a host's own connect replaces the top-level one
    router_config = "router.json5"   # swarm deploy usrpwd|mtls (or at the top level)

    [hosts.beta]
    robots = "1-4"

Relative paths are taken from the inventory file's folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from swarm.errors import InventoryError, LaunchError, SwarmError
from swarm.launch.spec import Parts, Placement, parse_robot_range
from swarm.protocol.fields import Fields, read_toml
from swarm.protocol.scenario import load_scenario

PART_NAMES = ("router", "world", "recorder")


@dataclass(frozen=True)
class Inventory:
    run: str
    scenario: str
    placements: dict[str, Placement]
    """Per host name, what it runs (robot ids checked against the scenario's n)."""
    records: bool
    """Whether some host runs the recorder (the world then waits for it)."""

    def placement(self, host: str) -> Placement:
        if host not in self.placements:
            raise InventoryError(f"no host {host!r} in the inventory (it has {self.hosts()})")
        return self.placements[host]

    def hosts(self) -> str:
        return ", ".join(self.placements)


def load_inventory(path: Path, n: int | None = None) -> Inventory:
    """Read and check an inventory: every robot on exactly one host, one world, at most one
    recorder. ``n`` overrides the scenario's robot count (``swarm up -n``)."""
    source = str(path)
    top = Fields(read_toml(path, InventoryError), "", source, InventoryError)
    base = path.parent

    def local(value: str) -> str:
        return str(base / value)

    run = top.text("run")
    scenario = top.text("scenario", "fig7")
    connect = tuple(top.strings("connect"))
    credentials = top.text("credentials", "") or None
    tls = top.text("tls", "") or None
    router_config = top.text("router_config", "") or None
    try:
        scenario_n = n if n is not None else load_scenario(_scenario_ref(scenario, base)).n
    except SwarmError as exc:
        raise InventoryError(f"{source}: scenario: {exc}") from None
    hosts = top.table_of("hosts")
    placements: dict[str, Placement] = {}
    owner: dict[str, str] = {}
    for name in list(hosts.table):
        host = hosts.table_of(name)
        parts = host.strings("parts")
        for part in parts:
            if part not in PART_NAMES:
                raise host.fail("parts", f"{part!r} is not one of {', '.join(PART_NAMES)}")
        robots_text = host.text("robots", "")
        try:
            robots = parse_robot_range(robots_text, scenario_n) if robots_text else ()
        except LaunchError as exc:
            raise host.fail("robots", str(exc).split(": ", 1)[1]) from None
        listen = tuple(host.strings("listen"))
        host_connect = tuple(host.strings("connect")) or connect
        host_router_config = host.text("router_config", "") or router_config
        if not host_connect:
            raise host.fail("connect", "missing (and no connect at the top level)")
        host.finish()
        for role in [*parts, *(f"robot {i}" for i in robots)]:
            if role in owner:
                raise host.fail(
                    "parts" if role in parts else "robots",
                    f"{role} is already on host {owner[role]!r}",
                )
            owner[role] = name
        placements[name] = Placement(
            parts=Parts(
                robots=robots,
                world="world" in parts,
                recorder="recorder" in parts,
                router="router" in parts,
            ),
            connect=host_connect,
            router_listen=listen,
            router_config=(
                local(host_router_config) if host_router_config and "router" in parts else None
            ),
            credentials_file=local(credentials) if credentials else None,
            tls_dir=local(tls) if tls else None,
            host=name,
        )
    hosts.finish()
    top.finish()
    missing = [f"robot {i}" for i in range(1, scenario_n + 1) if f"robot {i}" not in owner]
    if "world" not in owner:
        missing.insert(0, "world")
    if missing:
        raise InventoryError(f"{source}: no host runs {', '.join(missing)}")
    return Inventory(
        run=run,
        scenario=_scenario_ref(scenario, base),
        placements=placements,
        records="recorder" in owner,
    )


def _scenario_ref(scenario: str, base: Path) -> str:
    """A built-in name stays a name; a file is found next to the inventory."""
    candidate = base / scenario
    return str(candidate) if scenario.endswith((".toml", ".json")) else scenario
