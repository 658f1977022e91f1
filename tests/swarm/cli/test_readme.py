"""The commands in the README and docs as written: every flag they give exists on its
command, and the README's ``deploy`` lines run as they stand."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from swarm.cli import app

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / "README.md"
DOCS = [README, ROOT / "deploy" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUNNER = CliRunner()


def commands_in(doc: Path) -> list[str]:
    """Every ``swarm ...`` command line of a Markdown file: inline code, and lines of code
    blocks that start with ``swarm``, ``$ swarm`` or ``.venv/bin/swarm``."""
    text = doc.read_text(encoding="utf-8")
    inline = re.findall(r"`(swarm [^`]+)`", text)
    shell = re.findall(r"^\s*(?:\$ |\.venv/bin/)?(swarm [a-z].*)$", text, flags=re.MULTILINE)
    return [line.replace("\\|", "|").rstrip(" \\") for line in inline + shell]


def readme_commands() -> list[str]:
    return commands_in(README)


def documented_commands() -> list[str]:
    return sorted({line for doc in DOCS for line in commands_in(doc)})


def command_of(line: str) -> tuple[Any, list[str]]:
    """The (sub)command a README line names (typer's own click objects), and the rest."""
    command: Any = typer.main.get_command(app)
    words = line.split()[1:]
    while words and words[0].split("|")[0] in getattr(command, "commands", {}):
        command, words = command.commands[words[0].split("|")[0]], words[1:]
    return command, words


def flags_of(command: Any) -> set[str]:
    return {name for param in command.params for name in getattr(param, "opts", [])} | {
        name for param in command.params for name in getattr(param, "secondary_opts", [])
    }


@pytest.mark.parametrize("line", documented_commands())
def test_every_flag_the_docs_give_exists(line: str) -> None:
    command, words = command_of(line)
    given = {m for w in words for m in re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", w)}
    unknown = sorted(given - flags_of(command) - {"--help"})
    assert not unknown, f"docs: `{line}`: {command.name} has no {', '.join(unknown)}"


def _as_written(line: str, tmp_path: Path) -> list[str]:
    filled = (
        line.replace("DIR", str(tmp_path / "profile"))
        .replace("RUN", "lab-fig7")
        .replace("HOST", "10.0.0.1")
    )
    return shlex.split(filled)[1:]


@pytest.mark.parametrize(
    "line", [line for line in readme_commands() if re.match(r"swarm deploy \w+ -o ", line)]
)
def test_the_readme_deploy_commands_run_as_written(line: str, tmp_path: Path) -> None:
    result = RUNNER.invoke(app, _as_written(line, tmp_path))
    assert result.exit_code == 0, result.output
    assert (tmp_path / "profile" / "router.json5").is_file()
