"""``replay annotate import PATH FILE`` and ``replay annotate export PATH -o F.csv``.

Import writes truth (stamp, x, y[, id][, frame]) from a CSV or JSON file into the recording's
annotation sidecar; export writes the whole sidecar (events and truth) as CSV. Both keep the
sidecar's safety rules: hash check (``--force``), lock, ``.bak`` and atomic writes. The formats
are in replay.truth_import.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from replay.cli.common import handle_errors

RecordingArg = Annotated[Path, typer.Argument(help="The recording (bag file or bag folder).")]


@handle_errors
def import_cmd(
    path: RecordingArg,
    file: Annotated[Path, typer.Argument(help="CSV or JSON of stamp, x, y[, id][, frame].")],
    frame: Annotated[str, typer.Option(
        "--frame", help="Frame of rows without one (default: the scan's frame).")] = "",
    force: Annotated[bool, typer.Option(
        "--force", help="Write even if the sidecar was made for other recording bytes.")] = False,
) -> None:
    """Import truth positions into the annotation sidecar (used by frames and scoring)."""
    from replay.annotations import sidecar_path
    from replay.truth_import import import_truth

    done = import_truth(path, file, frame=frame, force=force)
    ids = ", ".join(done["ids"]) if done["ids"] else "none"
    typer.echo(f"{done['points']} truth points ({done['stamps']}, {done['from_s']:.2f} to "
               f"{done['to_s']:.2f} s; ids: {ids}) written to {sidecar_path(path)}")


@handle_errors
def export_cmd(
    path: RecordingArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="CSV file to write.")],
) -> None:
    """Write the annotation sidecar (events and imported truth) as CSV."""
    from replay.atomic import atomic_write_text
    from replay.truth_import import export_csv

    text = export_csv(path)
    atomic_write_text(out, text)
    typer.echo(f"{text.count(chr(10)) - 1} rows written to {out}")


def register(annotate_app: typer.Typer) -> None:
    annotate_app.command("import")(import_cmd)
    annotate_app.command("export")(export_cmd)
