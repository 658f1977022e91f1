from __future__ import annotations

from pathlib import Path

import pytest

from swarm.errors import InventoryError, LaunchError
from swarm.launch.inventory import load_inventory
from swarm.launch.spec import format_robot_range, parse_robot_range

EXAMPLE = Path(__file__).parents[3] / "deploy" / "inventory.example.toml"


def test_the_example_inventory_places_every_part_once() -> None:
    inventory = load_inventory(EXAMPLE)
    alpha, beta = inventory.placement("alpha"), inventory.placement("beta")
    assert inventory.run == "lab-fig7" and inventory.records
    assert alpha.parts.router and alpha.parts.world and alpha.parts.recorder
    assert alpha.parts.robots == (1, 2, 3, 4) and beta.parts.robots == (5, 6, 7, 8)
    assert alpha.connect == ("tcp/127.0.0.1:7447",) and beta.connect == ("tcp/10.0.0.1:7447",)
    assert alpha.router_config == str(EXAMPLE.parent / "router.json5")
    assert beta.router_config is None
    assert beta.credentials_file == str(EXAMPLE.parent / "credentials")


def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "lab.toml"
    path.write_text('run = "r"\nconnect = ["tcp/10.0.0.1:7447"]\n' + body)
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[hosts.a]\nparts = ["world"]\nrobots = "1-8"\n[hosts.b]\nrobots = "8"\n',
         "hosts.b.robots: robot 8 is already on host 'a'"),
        ('[hosts.a]\nparts = ["world"]\nrobots = "1-7"\n', "no host runs robot 8"),
        ('[hosts.a]\nrobots = "1-8"\n', "no host runs world"),
        ('[hosts.a]\nparts = ["wrld"]\n', "hosts.a.parts: 'wrld' is not one of"),
        ('[hosts.a]\nparts = ["world"]\nrobots = "1-9"\n', "hosts.a.robots: 1-9 is not within"),
        ('[hosts.a]\nparts = ["world"]\nrobot = "1-8"\n', "hosts.a.robot: unknown field"),
    ],
)  # fmt: skip
def test_a_broken_inventory_is_one_line_naming_the_field(
    tmp_path: Path, body: str, message: str
) -> None:
    with pytest.raises(InventoryError, match=r"lab\.toml") as caught:
        load_inventory(_write(tmp_path, body))
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def test_an_unknown_host_names_the_known_ones(tmp_path: Path) -> None:
    inventory = load_inventory(_write(tmp_path, '[hosts.a]\nparts = ["world"]\nrobots = "1-8"\n'))
    with pytest.raises(InventoryError, match="no host 'z' in the inventory \\(it has a\\)"):
        inventory.placement("z")


def test_robot_ranges_round_trip() -> None:
    assert parse_robot_range("5-8", 8) == (5, 6, 7, 8)
    assert parse_robot_range("1,3,5-6", 8) == (1, 3, 5, 6)
    assert parse_robot_range("all", 3) == (1, 2, 3)
    assert format_robot_range((1, 3, 5, 6)) == "1,3,5-6"
    for bad in ("0-2", "3-1", "x", "1-9"):
        with pytest.raises(LaunchError, match="--robots"):
            parse_robot_range(bad, 8)
