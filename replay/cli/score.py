"""``replay score`` and ``replay report``: the paper's mu per tracker and group, Table 1 reports.

PATH may be a recording (replayed first into ``--runs-out``, or its matching run folder there
reused), a ``runs/`` tree, one ``runs/<recording>/`` folder, or a ``replay batch`` /
``replay protocol`` output folder (its results.parquet). The ``--json`` layout is documented in
:mod:`replay.corpus`.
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

from replay.cli.common import ClockOpt, RigOpt, frame_overrides, handle_errors
from replay.errors import ConfigError


class GroupBy(enum.StrEnum):
    SPEED = "speed"
    CLOTHING = "clothing"
    SCENARIO = "scenario"
    GROUP = "group"


PathsArg = Annotated[list[Path], typer.Argument(
    help="Recordings, runs/ trees, runs/<recording>/ folders, or batch and protocol output "
    "folders.", show_default=False)]
TrackerOpt = Annotated[list[str] | None, typer.Option(
    "--tracker", "-t", help="Only these trackers (repeatable). Default: every table found.",
    show_default=False)]
ConfigOpt = Annotated[Path | None, typer.Option(
    "--config", help="TOML config for replaying recordings (and their scoring).",
    show_default=False)]
RunsOutOpt = Annotated[Path, typer.Option(
    "--runs-out", help="Where replayed recordings write their run folders.")]


def _corpus(paths: list[Path], tracker: list[str] | None, group_by: GroupBy | None,
            config: Path | None, runs_out: Path, *, keep_frames: bool = False,
            frame_sets: list[str] | None = None) -> Any:
    from replay.config import load_config
    from replay.corpus import score_corpus

    sets = frame_sets or []
    cfg = load_config(config, sets) if config is not None or sets else None
    corpus = score_corpus(paths, list(tracker or ()), group_by=None if group_by is None
                          else str(group_by), scoring=None if config is None or cfg is None
                          else cfg.scoring, replay_cfg=cfg, runs_root=runs_out,
                          keep_frames=keep_frames)
    for folder in corpus.reused:
        typer.echo(f"reused {folder} (same recording bytes, config and trackers; delete it to "
                   "replay again)", err=True)
    return corpus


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
        "--group-by", help="Group by speed, clothing, scenario or group (the hard suite's).",
        show_default=False)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the score JSON.")] = False,
    as_csv: Annotated[bool, typer.Option(
        "--csv", help="Print the per-group table as CSV (with --per-run: the per-run rows).")
    ] = False,
    per_run: Annotated[bool, typer.Option(
        "--per-run", help="With --csv: one row per run instead of per group.")] = False,
    episodes: Annotated[bool, typer.Option(
        "--episodes", help="List every false-positive and lost episode with its cause.")] = False,
    config: ConfigOpt = None,
    runs_out: RunsOutOpt = Path("runs"),
    rig: RigOpt = None,
    clock: ClockOpt = None,
) -> None:
    """Score runs by the paper's protocol: mu = 0.5 (1 + sum l / sum L - N_f / N) per group.

    A recording is replayed into --runs-out first, unless its run folder there already holds a
    whole run of the same bytes, config and trackers. Runs of one tracker made with different
    configs are scored apart, as tracker@<config hash>.
    """
    if as_json and as_csv:
        raise ConfigError("--json and --csv are alternatives: give one")
    corpus = _corpus(paths, tracker, group_by, config, runs_out,
                     frame_sets=frame_overrides(rig, clock))
    if as_json:
        typer.echo(corpus.to_json(), nl=False)
        return
    if as_csv:
        from replay.jsonable import jsonable

        rows = corpus.runs if per_run else _groups_rows(corpus)
        typer.echo(_to_csv(jsonable(rows)), nl=False)
        return
    console = Console(soft_wrap=True)
    table = Table(show_edge=False, pad_edge=False)
    group_rows = _groups_rows(corpus)
    # labels such as mil@<hash8> are never cut: other columns give way on a narrow terminal
    label_w = max([len(str(r["tracker"])) for r in group_rows] + [len("tracker")])
    for col in ("tracker", "group", "N", "N_f", "sum l m", "sum L m", "mu", "unscored", "basis",
                "MOTA"):
        table.add_column(col, justify="left" if col in ("tracker", "group") else "right",
                         no_wrap=col == "tracker", min_width=label_w if col == "tracker" else None)
    for r in group_rows:
        sums = ((_num(r["sum_l_m"], "{:.1f}"), _num(r["sum_L_m"], "{:.1f}"))
                if r.get("mu_basis") != "time" else
                (_num(r.get("sum_l_s"), "{:.1f} s"), _num(r.get("sum_L_s"), "{:.1f} s")))
        table.add_row(r["tracker"], r["group"], str(r["N"]), str(r["N_f"]), *sums, _num(r["mu"]),
                      str(r["unscored"]), r.get("mu_basis") or "distance",
                      _num((r.get("clear_mot") or {}).get("mota"), "{:.3f}"))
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
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the tables and plots.")],
    tracker: TrackerOpt = None,
    group_by: Annotated[GroupBy | None, typer.Option(
        "--group-by", help="Group runs by speed (default), clothing, scenario or group.")
        ] = GroupBy.SPEED,
    paper_reference: Annotated[bool, typer.Option(
        "--paper-reference", help="Add the paper's own Table 1 as reference columns.")] = False,
    bootstrap: Annotated[int, typer.Option(
        "--bootstrap", min=100, help="Bootstrap resamples for mu's 95% interval.")] = 2000,
    seed: Annotated[int, typer.Option("--seed", help="Bootstrap seed.")] = 0,
    config: ConfigOpt = None,
    runs_out: RunsOutOpt = Path("runs"),
    rig: RigOpt = None,
    clock: ClockOpt = None,
) -> None:
    """Write a Table 1 style report (Markdown, CSV, score JSON, plots) into --out."""
    from replay.report import build_report, write_report

    corpus = _corpus(paths, tracker, group_by, config, runs_out, keep_frames=True,
                     frame_sets=frame_overrides(rig, clock))
    rep = build_report(corpus, paper_reference=paper_reference, n_boot=bootstrap, seed=seed)
    written = write_report(rep, out)
    typer.echo(rep.markdown())
    typer.echo("wrote: " + ", ".join(str(p) for p in written))


def register(app: typer.Typer) -> None:
    app.command("score")(score)
    app.command("report")(report)
