"""One Table 1 from protocols run in parts: ``replay protocol --merge PART... --out DIR``.

The full protocol is 200 recordings and 1000 tracker runs: hours on one machine. Its runs are
independent, so it can be run in parts, each a seed range of the same protocol
(``replay protocol --runs 10 --seed 0``, ``--runs 10 --seed 10``, ...), on several machines or
one after the other, and the parts merged. A part's ``results.parquet`` is all a merge needs
(it carries every field Table 1 reads, and its protocol's settings in its manifest), so the
parts to keep are small files; their recordings and unit folders can go.

A merge refuses parts that are not the same protocol: another loop or run length, another
replay version, a column whose config differs, or a run present twice. What it covers is said
in its ``protocol.md``: the full protocol only when the parts' seeds are exactly 0 to 49.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replay.atomic import atomic_write_text
from replay.errors import ConfigError, OutputError
from replay.protocol import (
    PROTOCOL_FILE,
    REPORT_DIR,
    RESULTS_FILE,
    Column,
    Loop,
    full_scale,
    parse_column,
    protocol_markdown,
    seeds_of,
    seeds_per_column,
)

#: The settings every part must share (from each part's manifest ``protocol`` block).
SAME = ("loop", "duration_s", "replay_version")


@dataclass(frozen=True)
class Part:
    """One protocol's results, as a merge reads them."""

    path: Path
    manifest: dict[str, Any]
    state: dict[str, Any]  # the manifest's ``protocol`` block
    rows: Any  # pandas DataFrame
    sha256: str


@dataclass(frozen=True)
class MergeResult:
    out_dir: Path
    parts: list[Part]
    results: Any  # pandas DataFrame, every part's rows
    markdown: str
    full: bool


def results_path(part: str | Path) -> Path:
    """A part is a protocol folder or its ``results.parquet``."""
    p = Path(part)
    return p / RESULTS_FILE if p.is_dir() else p


def read_part(part: str | Path) -> Part:
    """A protocol's ``results.parquet`` and the protocol settings in its manifest."""
    import pandas as pd
    import pyarrow as pa

    from replay.manifest import read_parquet_manifest

    path = results_path(part)
    if not path.is_file():
        raise ConfigError("no protocol results here (no results.parquet)", path=Path(part))
    try:
        man = read_parquet_manifest(path) or {}
        rows = pd.read_parquet(path)
    except (OSError, ValueError, pa.ArrowException) as err:
        raise ConfigError(f"unreadable protocol results: {err}", path=path) from err
    state = man.get("protocol")
    if not isinstance(state, dict):
        raise ConfigError("not the results of a replay protocol (no protocol settings in its "
                          "manifest)", path=path)
    return Part(path, man, state, rows, hashlib.sha256(path.read_bytes()).hexdigest())


def part_labels(part: Part) -> list[str]:
    """The labels of a part's columns, in its protocol's order."""
    return [parse_column(s).label for s in part.state.get("columns", [])]


def units_per_column(part: Part) -> int:
    """How many units its protocol made for each of its columns."""
    return int(part.state.get("units") or 0) // max(1, len(part.state.get("columns", [])))


def check_parts(parts: Sequence[Part]) -> list[Column]:
    """The columns of the merge, in order; a ConfigError names the first part that does not
    belong with the others."""
    if not parts:
        raise ConfigError("--merge needs at least one protocol folder or results.parquet")
    first = parts[0]
    configs: dict[str, tuple[str, Path]] = {}
    seen: dict[tuple[str, str], Path] = {}
    specs: list[str] = []
    for part in parts:
        for key in SAME:
            if part.state.get(key) != first.state.get(key):
                raise ConfigError(
                    f"not the same protocol as {first.path}: {key} "
                    f"{first.state.get(key)!r} there, {part.state.get(key)!r} here", path=part.path)
        specs += [s for s in part.state.get("columns", []) if s not in specs]
        for label, cfg_hash in part.rows[["tracker", "config_hash"]].drop_duplicates().itertuples(
                index=False):
            other = configs.setdefault(label, (cfg_hash, part.path))
            if other[0] != cfg_hash:
                raise ConfigError(f"column {label!r} ran with another config than in {other[1]}",
                                  path=part.path)
        for label, rec in part.rows[["tracker", "recording"]].itertuples(index=False):
            where = seen.setdefault((label, rec), part.path)
            if where != part.path:
                raise ConfigError(f"{label} on {rec} is in {where} too: parts must be disjoint "
                                  f"seed ranges", path=part.path)
    return [parse_column(s) for s in specs]


def only_columns(parts: Sequence[Part], labels: Sequence[str]) -> list[Part]:
    """The parts with only the columns labelled ``labels``: a column whose tracker changed is
    left out of the parts made before, and merged from a part that ran it again."""
    import dataclasses

    have = {label for p in parts for label in part_labels(p)}
    unknown = [label for label in labels if label not in have]
    if unknown:
        raise ConfigError(f"-t {unknown[0]!r}: no such column in the parts (they have: "
                          f"{', '.join(sorted(have))})", path=parts[0].path if parts else None)
    out = []
    for p in parts:
        kept = [s for s, label in zip(p.state.get("columns", []), part_labels(p), strict=True)
                if label in labels]
        state = {**p.state, "columns": kept, "units": units_per_column(p) * len(kept)}
        rows = p.rows[p.rows["tracker"].isin(labels)].reset_index(drop=True)
        out.append(dataclasses.replace(p, state=state, rows=rows))
    return [p for p in out if p.state["columns"]]


def merged_renderers(parts: Sequence[Part], recordings: int) -> dict[str, int]:
    """Recordings per camera renderer of a merge. The parts' own counts are of the recordings
    each part made, which parts of the same seeds share (open loop) and a part cut to fewer
    columns still counts; so with one renderer throughout it is the merge's ``recordings``,
    and only a mix of renderers falls back to the parts' sums."""
    out: dict[str, int] = {}
    for p in parts:
        for k, v in (p.state.get("renderers") or {}).items():
            out[k] = out.get(k, 0) + int(v)
    return {k: recordings for k in out} if len(out) == 1 else out


def merged_rows(parts_in: Sequence[str | Path], labels: Sequence[str] | None = None
                ) -> tuple[list[Part], list[Column], Any]:
    """The parts read and checked (only the columns ``labels``, when given), the merge's
    columns, and every part's rows in one frame."""
    import pandas as pd

    parts = [read_part(p) for p in parts_in]
    if labels:
        parts = only_columns(parts, labels)
    columns = check_parts(parts)
    df = pd.concat([p.rows for p in parts], ignore_index=True)
    df = df.sort_values(["tracker", "recording"], kind="stable").reset_index(drop=True)
    if parts and Loop(parts[0].state["loop"]) is Loop.OPEN:
        # open loop: parts of the same seeds made the same recordings, each in its own folder;
        # one path per recording, so the report counts each once
        df["recording_path"] = df.groupby("recording_sha256")["recording_path"].transform(
            "first")
    return parts, columns, df


def merge_protocols(parts_in: Sequence[str | Path], out_dir: str | Path,
                    labels: Sequence[str] | None = None) -> MergeResult:
    """Read, check and merge the parts (only the columns ``labels``, when given); write
    ``DIR/results.parquet``, ``DIR/report/`` and ``DIR/protocol.md`` as a protocol run in one go
    would (no per-frame plots: the parts' frame tables are not needed, so they are not
    read)."""
    from replay.batch import write_results
    from replay.config import ReplayConfig
    from replay.report import write_report

    parts, columns, df = merged_rows(parts_in, labels)
    out = Path(out_dir)
    if any(out.resolve() == p.path.parent.resolve() for p in parts):
        raise OutputError("--out must not be one of the parts", path=out)
    report = report_of(df)
    write_report(report, out / REPORT_DIR)
    first = parts[0].state
    part_seeds = [(int(p.state["seed"]), int(p.state["runs"])) for p in parts]
    # closed loop: a recording per run (two may be equal, e.g. a robot that never moved);
    # open loop: parts of the same seeds made the same recordings
    n_recordings = len(df) if Loop(first["loop"]) is Loop.CLOSED \
        else int(df["recording_sha256"].nunique())
    renderers = merged_renderers(parts, n_recordings)
    short = missing_runs(parts, columns)
    own_labels = [part_labels(p) for p in parts]
    text = protocol_markdown(
        report.markdown(), runs=0, duration_s=first.get("duration_s"), seed=0,
        recordings=n_recordings, units=len(df),
        loop=Loop(first["loop"]), columns=columns, renderers=renderers, parts=part_seeds,
        part_columns=own_labels,
        notes=[f"Missing (units that failed in their part): {'; '.join(short)}."] if short
        else [])
    seeds = sorted(set(seeds_of(part_seeds)))
    full = full_scale(seeds_per_column(part_seeds, own_labels, columns),
                      first.get("duration_s")) and not short
    totals = {k: sum(p.state.get(k) or 0 for p in parts)
              for k in ("recordings", "units", "simulated_s")}
    state = {**first, **totals, "seed": min(seeds), "runs": len(seeds), "seeds": seeds,
             "columns": [c.spec() for c in columns], "renderers": renderers,
             "parts": [{"file": str(p.path), "sha256": p.sha256, "seed": p.state["seed"],
                        "runs": p.state["runs"], "rows": len(p.rows)} for p in parts]}
    recordings = dict(zip(df["recording"], df["recording_sha256"], strict=True))
    own: dict[str, Any] = {k: parts[0].manifest[k] for k in ("config", "config_sha256", "seed")
           if k in parts[0].manifest}  # the parts' config, not this process's default
    write_results(df, out / RESULTS_FILE, ReplayConfig(), recordings,
                  extra={**own, "protocol": state})
    atomic_write_text(out / PROTOCOL_FILE, text)
    atomic_write_text(out / REPORT_DIR / "table1.md", text)
    return MergeResult(out, parts, df, text, full)


def missing_runs(parts: Sequence[Part], columns: Sequence[Column]) -> list[str]:
    """``"LABEL: n of m in PART"`` for each part and each of its own columns with fewer rows
    than its protocol made units for (a unit that failed leaves no row)."""
    out = []
    for part in parts:
        per_column = units_per_column(part)
        counts = part.rows["tracker"].value_counts()
        own = part_labels(part)
        out += [f"{c.label}: {int(counts.get(c.label, 0))} of {per_column} in {part.path}"
                for c in columns if c.label in own and int(counts.get(c.label, 0)) < per_column]
    return out


def report_of(df: Any) -> Any:
    """Table 1 (``replay.report.Report``, grouped by speed, beside the paper's) of protocol
    results rows, from the rows alone."""
    from replay.corpus import CorpusScore, aggregate
    from replay.report import build_report

    runs = [_run(r) for r in df.to_dict("records")]
    return build_report(CorpusScore("speed", runs, aggregate(runs, "speed"), [], {}),
                        paper_reference=True)


def _run(row: dict[str, Any]) -> dict[str, Any]:
    """A results row as the corpus scorer's run: numpy scalars to Python, NaN back to None."""
    from replay.batch import _clean

    out = _clean({k: v.item() if hasattr(v, "item") else v for k, v in row.items()})
    out["scored"] = bool(out.get("scored"))
    return out
