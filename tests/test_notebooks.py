"""Both notebooks execute top to bottom (nbclient); the annotation button saves through the library.

They run on the bundled sample recording when ``recordings/`` has one, else on a synthetic run
folder (tables from ``runs_synth`` beside a tiny synthetic recording). The notebooks read their
parameters from ``REPLAY_RUN_DIR`` / ``REPLAY_RECORDING`` / ``REPLAY_TRACKERS``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from runs_synth import T0_NS, make_table, write_run
from synth import SynthSpec, write_recording

from replay.annotations import load_annotations

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("ipywidgets")
pytest.importorskip("rerun_notebook")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.fixture(scope="module")
def run_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Run folder and recording for the notebooks: the sample's, or synthetic ones."""
    from replay.samples import sample_recordings

    root = tmp_path_factory.mktemp("nb")
    samples = sample_recordings()
    if samples:
        import shutil

        from replay.corpus import ensure_run

        rec = root / samples[0].name  # a copy, so the test's annotations stay out of the repo
        (shutil.copytree if samples[0].is_dir() else shutil.copy2)(samples[0], rec)
        run = ensure_run(rec, runs_root=root / "runs", end_s=3.0)  # a short window: fast
        return {"REPLAY_RUN_DIR": str(run.path), "REPLAY_RECORDING": str(rec)}
    rec = root / "walk"
    write_recording(rec, SynthSpec(duration_s=0.5, images=False))
    run = write_run(root / "runs", "walk", {"alg1": make_table(80),
                                            "mil": make_table(80, fp=range(30, 36))},
                    recording=rec)
    return {"REPLAY_RUN_DIR": str(run), "REPLAY_RECORDING": str(rec)}


def _execute(name: str, env: dict[str, str], monkeypatch: pytest.MonkeyPatch, cwd: Path,
             extra: str = "") -> object:
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    if extra:
        nb.cells.append(nbformat.v4.new_code_cell(extra))
    client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3",
                                     resources={"metadata": {"path": str(cwd)}})
    client.execute()
    return nb


def _text(cell: object) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.get("output_type") == "stream")


def test_explore_run_executes(run_env: dict[str, str], monkeypatch: pytest.MonkeyPatch,
                              tmp_path: Path) -> None:
    nb = _execute("explore_run", run_env, monkeypatch, tmp_path)
    text = "\n".join(_text(c) for c in nb.cells if c.cell_type == "code")
    assert "scored by" in text
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if "image/png" in o.get("data", {})]
    assert images, "the plots were drawn"


def test_annotation_button_saves_at_the_viewer_cursor(run_env: dict[str, str],
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      tmp_path: Path) -> None:
    rec = Path(run_env["REPLAY_RECORDING"])
    before = len(load_annotations(rec))
    from replay.corpus import find_runs, read_table

    run = find_runs(Path(run_env["REPLAY_RUN_DIR"]))[0]
    stamps = read_table(next(iter(run.tables.values())))["stamp_ns"].tolist()
    t_ns = int(stamps[len(stamps) // 2]) if stamps else T0_NS
    extra = (
        "from rerun.notebook import TimelineChangeEvent, TimeUpdateEvent\n"
        "base = dict(application_id='replay', recording_id='r', segment_id=None)\n"
        "on_viewer_event(TimelineChangeEvent(**base, timeline='frame', time=0.0))\n"
        f"on_viewer_event(TimelineChangeEvent(**base, timeline='ros_time', time={float(t_ns)!r}))\n"
        f"on_viewer_event(TimeUpdateEvent(**base, time={float(t_ns)!r}))\n"
        "tracker_box.value = 'mil'\n"
        "note_box.value = 'synthetic click'\n"
        "mark_button.click()\n"
        "print(status.value)\n"
    )
    nb = _execute("annotate_false_positives", run_env, monkeypatch, tmp_path, extra)
    assert "saved" in _text(nb.cells[-1])
    events = load_annotations(rec)
    assert len(events) == before + 1
    new = next(e for e in events if e.note == "synthetic click")
    assert (new.tracker, new.kind, new.source) == ("mil", "false_positive", "notebook")
    assert abs(new.t_ns - t_ns) < 1000  # the cursor travels as a float of ns
