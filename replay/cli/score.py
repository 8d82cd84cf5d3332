"""``replay score`` and ``replay report``: the paper's mu per tracker and group, Table 1 reports.

PATH may be a recording (replayed first into ``--runs-out``), a ``runs/`` tree or one
``runs/<recording>/`` folder. The ``--json`` layout is documented in :mod:`replay.corpus`.
"""

from __future__ import annotations

import csv
import enum
import io
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from replay.cli.common import handle_errors
from replay.errors import ConfigError


class GroupBy(enum.StrEnum):
    SPEED = "speed"
    CLOTHING = "clothing"
    SCENARIO = "scenario"


PathsArg = Annotated[list[Path], typer.Argument(
    help="Recordings, runs/ trees or runs/<recording>/ folders.", show_default=False)]
TrackerOpt = Annotated[list[str] | None, typer.Option(
    "--tracker", "-t", help="Only these trackers (repeatable). Default: every table found.",
    show_default=False)]
ConfigOpt = Annotated[Path | None, typer.Option(
    "--config", help="TOML config for replaying recordings (and their scoring).",
    show_default=False)]
RunsOutOpt = Annotated[Path, typer.Option(
    "--runs-out", help="Where replayed recordings write their run folders.")]


def _corpus(paths: list[Path], tracker: list[str] | None, group_by: GroupBy | None,
            config: Path | None, runs_out: Path, *, keep_frames: bool = False) -> Any:
    from replay.config import load_config
    from replay.corpus import score_corpus

    cfg = load_config(config) if config is not None else None
    return score_corpus(paths, list(tracker or ()), group_by=None if group_by is None
                        else str(group_by), scoring=None if cfg is None else cfg.scoring,
                        replay_cfg=cfg, runs_root=runs_out, keep_frames=keep_frames)


def _num(v: Any, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def _groups_rows(corpus: Any) -> list[dict[str, Any]]:
    return [{"tracker": t, "group": g, **agg}
            for t, groups in corpus.groups.items() for g, agg in groups.items()]


def _to_csv(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys})
    return buf.getvalue()


def _causes_table(corpus: Any) -> Table:
    """Episodes per tracker, kind and cause over every run (replay.attribution)."""
    from replay.attribution import CAUSES

    table = Table(title="episodes by cause", show_edge=False, pad_edge=False)
    for col in ("tracker", "kind", "episodes", *CAUSES):
        table.add_column(col, justify="left" if col in ("tracker", "kind") else "right")
    for t in sorted({r["tracker"] for r in corpus.runs}):
        rows = [r for r in corpus.runs if r["tracker"] == t and r["scored"]]
        for kind, key in (("FP", "fp"), ("lost", "lost")):
            counts = [sum(int(r.get(f"{key}_{c}") or 0) for r in rows) for c in CAUSES]
            table.add_row(t, kind, str(sum(counts)), *(str(n) for n in counts))
    return table


def _episodes_table(corpus: Any) -> Table:
    table = Table(title="episodes", show_edge=False, pad_edge=False)
    for col in ("tracker", "recording", "t s", "kind", "s", "cause", "detail"):
        table.add_column(col, justify="right" if col in ("t s", "s") else "left")
    for e in corpus.episodes:
        table.add_row(e["tracker"], e["recording"], f"{e['t_s']:.1f}",
                      "FP" if e["kind"] == "false_positive" else "lost",
                      f"{e['duration_s']:.1f}", e["cause"], e["detail"])
    return table


@handle_errors
def score(
    paths: PathsArg,
    tracker: TrackerOpt = None,
    group_by: Annotated[GroupBy | None, typer.Option(
        "--group-by", help="Group by speed, clothing or scenario.", show_default=False)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the score JSON.")] = False,
    as_csv: Annotated[bool, typer.Option(
        "--csv", help="Print the per-group table as CSV (with --runs: the per-run rows).")] = False,
    runs: Annotated[bool, typer.Option("--runs", help="With --csv: one row per run.")] = False,
    episodes: Annotated[bool, typer.Option(
        "--episodes", help="List every false-positive and lost episode with its cause.")] = False,
    config: ConfigOpt = None,
    runs_out: RunsOutOpt = Path("runs"),
) -> None:
    """Score runs by the paper's protocol: mu = 0.5 (1 + sum l / sum L - N_f / N) per group."""
    if as_json and as_csv:
        raise ConfigError("--json and --csv are alternatives: give one")
    corpus = _corpus(paths, tracker, group_by, config, runs_out)
    if as_json:
        typer.echo(corpus.to_json(), nl=False)
        return
    if as_csv:
        from replay.jsonable import jsonable

        rows = corpus.runs if runs else _groups_rows(corpus)
        typer.echo(_to_csv(jsonable(rows)), nl=False)
        return
    console = Console(soft_wrap=True)
    table = Table(show_edge=False, pad_edge=False)
    for col in ("tracker", "group", "N", "N_f", "sum l m", "sum L m", "mu", "unscored"):
        table.add_column(col, justify="left" if col in ("tracker", "group") else "right")
    for r in _groups_rows(corpus):
        table.add_row(r["tracker"], r["group"], str(r["N"]), str(r["N_f"]),
                      _num(r["sum_l_m"], "{:.1f}"), _num(r["sum_L_m"], "{:.1f}"), _num(r["mu"]),
                      str(r["unscored"]))
    console.print(table)
    console.print(_causes_table(corpus))
    if episodes:
        console.print(_episodes_table(corpus))
    for r in corpus.runs:
        if not r["scored"]:
            console.print(f"unscored: {r['recording']} / {r['tracker']}: {r['note']}",
                          highlight=False)
    if corpus.disagreements:
        console.print(f"{len(corpus.disagreements)} place(s) where truth and annotations "
                      "disagree (see --json)", highlight=False)


@handle_errors
def report(
    paths: PathsArg,
    out: Annotated[Path, typer.Option("--out", help="Folder for the tables and plots.")],
    tracker: TrackerOpt = None,
    group_by: Annotated[GroupBy | None, typer.Option(
        "--group-by", help="Group runs by speed (default), clothing or scenario.")] = GroupBy.SPEED,
    paper_reference: Annotated[bool, typer.Option(
        "--paper-reference", help="Add the paper's own Table 1 as reference columns.")] = False,
    bootstrap: Annotated[int, typer.Option(
        "--bootstrap", min=100, help="Bootstrap resamples for mu's 95% interval.")] = 2000,
    seed: Annotated[int, typer.Option("--seed", help="Bootstrap seed.")] = 0,
    config: ConfigOpt = None,
    runs_out: RunsOutOpt = Path("runs"),
) -> None:
    """Write a Table 1 style report (Markdown, CSV, score JSON, plots) into --out."""
    from replay.report import build_report, write_report

    corpus = _corpus(paths, tracker, group_by, config, runs_out, keep_frames=True)
    rep = build_report(corpus, paper_reference=paper_reference, n_boot=bootstrap, seed=seed)
    written = write_report(rep, out)
    typer.echo(rep.markdown())
    typer.echo("wrote: " + ", ".join(str(p) for p in written))


def register(app: typer.Typer) -> None:
    app.command("score")(score)
    app.command("report")(report)
