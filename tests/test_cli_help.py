"""Help reads as documentation: no Python type labels, no {path}, no RST; options consistent."""

from __future__ import annotations

from typing import Any

import pytest
import typer
from typer import _click as click
from typer.testing import CliRunner

from replay.cli import app


def _commands() -> list[list[str]]:
    root = typer.main.get_command(app)
    out: list[list[str]] = [[]]

    def walk(cmd: click.Command, prefix: list[str]) -> None:
        if hasattr(cmd, "commands"):
            for name, sub in getattr(cmd, "commands", {}).items():
                out.append([*prefix, name])
                walk(sub, [*prefix, name])

    walk(root, [])
    return out


COMMANDS = _commands()


def test_every_command_is_listed() -> None:
    names = {" ".join(c) for c in COMMANDS}
    for name in ("info", "run", "score", "report", "batch", "protocol", "sim", "annotate add",
                 "annotate suggest"):
        assert name in names


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: " ".join(c) or "replay")
def test_help_has_no_type_labels_or_markup(cmd: list[str]) -> None:
    res = CliRunner().invoke(app, [*cmd, "--help"], terminal_width=200)
    assert res.exit_code == 0, res.output
    for bad in ("<bool>", "<list[", "{path", "{paths", "``", "<list"):
        assert bad not in res.output, (bad, res.output)


def _option(cmd: list[str], name: str) -> Any:
    node: click.Command = typer.main.get_command(app)
    ctx = click.Context(node)
    for part in cmd:
        node = node.get_command(ctx, part)  # type: ignore[attr-defined]
        ctx = click.Context(node, parent=ctx)
    for p in node.get_params(ctx):
        if p.param_type_name == "option" and name in p.opts:
            return p
    return None


@pytest.mark.parametrize("cmd", COMMANDS[1:], ids=lambda c: " ".join(c))
def test_out_options_take_dash_o_and_frame_readers_take_rig_and_clock(cmd: list[str]) -> None:
    if cmd == ["annotate"]:
        return
    out = _option(cmd, "--out")
    if out is not None:
        assert "-o" in out.opts
        assert out.required or out.show_default is not False
    if cmd[0] in ("run", "score", "report", "batch", "info") or cmd[:2] in (
            ["annotate", "add"], ["annotate", "list"]):
        assert _option(cmd, "--rig") is not None
        assert _option(cmd, "--clock") is not None


def test_score_per_run_is_a_flag_and_runs_means_a_number_elsewhere() -> None:
    assert _option(["score"], "--runs") is None
    per_run = _option(["score"], "--per-run")
    assert per_run is not None
    assert per_run.is_flag
    for cmd in (["sim"], ["protocol"]):
        runs = _option(cmd, "--runs")
        assert runs is not None
        assert not runs.is_flag
