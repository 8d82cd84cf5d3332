"""Sidecar annotations: schema, safe writes (lock, .bak, atomic), hash checks, suggestions."""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from types import SimpleNamespace

import pytest
from runs_synth import NS, T0_NS, make_table, write_run

from replay.annotations import (
    AnnotationEvent,
    Kind,
    ViewerCursor,
    add_annotations,
    load_annotations,
    mark_from_viewer_event,
    new_event,
    parse_time_ns,
    read_sidecar,
    remove_annotation,
    sidecar_path,
)
from replay.errors import AnnotationError
from replay.manifest import recording_hash
from replay.suggest import suggest_disagreements, suggest_run, suggest_table


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    """A stand-in bag folder: annotations only need its bytes for the hash."""
    rec = tmp_path / "bags" / "run1"
    rec.mkdir(parents=True)
    (rec / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (rec / "run1_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"x" * 64)
    return rec


def test_sidecar_path_is_beside_folder_or_file(tmp_path: Path) -> None:
    assert sidecar_path(tmp_path / "bags" / "run1") == tmp_path / "bags" / "run1.annotations.json"
    assert sidecar_path(tmp_path / "x.mcap") == tmp_path / "x.mcap.annotations.json"


def test_no_sidecar_gives_no_events(recording: Path) -> None:
    assert load_annotations(recording) == []


def test_add_and_load_round_trip(recording: Path) -> None:
    ev = new_event("mil", Kind.FALSE_POSITIVE, T0_NS + 12 * NS, T0_NS + 14 * NS, note="table leg")
    add_annotations(recording, [ev])
    assert load_annotations(recording) == [ev]
    doc = json.loads(sidecar_path(recording).read_text())
    assert doc["schema"] == "replay.annotations/1"
    assert doc["recording"] == {"path": str(recording), "sha256": recording_hash(recording)}
    assert doc["events"][0]["kind"] == "false_positive"
    assert doc["events"][0]["source"] == "cli"


def test_previous_version_is_kept_as_bak(recording: Path) -> None:
    add_annotations(recording, [new_event("mil", "note", T0_NS)])
    first = sidecar_path(recording).read_bytes()
    add_annotations(recording, [new_event("mil", "ok", T0_NS + NS)])
    bak = sidecar_path(recording).with_name("run1.annotations.json.bak")
    assert bak.read_bytes() == first
    assert len(load_annotations(recording)) == 2


def test_remove_by_id_and_prefix(recording: Path) -> None:
    a, b = new_event("mil", "note", T0_NS), new_event("alg1", "note", T0_NS + 1)
    add_annotations(recording, [a, b])
    assert remove_annotation(recording, a.id) == a
    assert remove_annotation(recording, b.id[:6]) == b
    assert load_annotations(recording) == []
    with pytest.raises(AnnotationError, match="no event"):
        remove_annotation(recording, "nope")


@pytest.mark.parametrize(("mutate", "message"), [
    (lambda d: d.update(schema="replay.annotations/0"), "schema"),
    (lambda d: d["events"][0].update(kind="maybe"), "unknown kind"),
    (lambda d: d["events"][0].update(source="robot"), "unknown source"),
    (lambda d: d["events"][0].update(t_ns="12"), "wrong type"),
    (lambda d: d["events"][0].pop("tracker"), "missing 'tracker'"),
    (lambda d: d["events"][0].update(t_end_ns=d["events"][0]["t_ns"] - 1), "before"),
    (lambda d: d["events"].append(dict(d["events"][0])), "duplicate"),
    (lambda d: d.update(events={}), "list"),
])
def test_invalid_files_are_reported_and_never_overwritten(recording: Path, mutate,
                                                          message: str) -> None:
    add_annotations(recording, [new_event("mil", "note", T0_NS)])
    side = sidecar_path(recording)
    doc = json.loads(side.read_text())
    mutate(doc)
    side.write_text(json.dumps(doc))
    before = side.read_bytes()
    with pytest.raises(AnnotationError, match=message):
        load_annotations(recording)
    with pytest.raises(AnnotationError, match=message):
        add_annotations(recording, [new_event("mil", "note", T0_NS)])
    assert side.read_bytes() == before


def test_corrupt_json_is_untouched_byte_for_byte(recording: Path) -> None:
    side = sidecar_path(recording)
    side.write_bytes(b'{"schema": "replay.annotations/1", "events": [\x00 truncated')
    before = side.read_bytes()
    with pytest.raises(AnnotationError, match="not valid JSON") as err:
        add_annotations(recording, [new_event("mil", "note", T0_NS)])
    assert str(side) in str(err.value)
    assert side.read_bytes() == before
    assert not side.with_name(side.name + ".bak").exists()


def test_hash_mismatch_is_refused_unless_forced(recording: Path) -> None:
    add_annotations(recording, [new_event("mil", "note", T0_NS)])
    (recording / "run1_0.mcap").write_bytes(b"other bytes")
    before = sidecar_path(recording).read_bytes()
    with pytest.raises(AnnotationError, match="does not match"):
        add_annotations(recording, [new_event("mil", "note", T0_NS + 1)])
    assert sidecar_path(recording).read_bytes() == before
    add_annotations(recording, [new_event("mil", "note", T0_NS + 1)], force=True)
    f = read_sidecar(recording)
    assert f is not None
    assert len(f.events) == 2
    assert f.recording_sha256 == recording_hash(recording)


def _add_many(recording: str, tracker: str, n: int, go) -> None:
    go.wait()
    for i in range(n):
        add_annotations(Path(recording), [new_event(tracker, "note", T0_NS + i)])


def test_concurrent_writers_lose_no_event(recording: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    go = ctx.Event()
    procs = [ctx.Process(target=_add_many, args=(str(recording), t, 15, go))
             for t in ("alg1", "mil")]
    for p in procs:
        p.start()
    go.set()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0]
    events = load_annotations(recording)
    assert len(events) == 30
    assert sorted(e.tracker for e in events) == ["alg1"] * 15 + ["mil"] * 15


@pytest.mark.parametrize(("text", "expected"), [
    ("12.3", T0_NS + 12_300_000_000),
    ("0", T0_NS),
    ("1700000012300000000ns", 1_700_000_012_300_000_000),
    ("1700000012300000000", 1_700_000_012_300_000_000),
])
def test_parse_time(text: str, expected: int) -> None:
    assert parse_time_ns(text, T0_NS) == expected


def test_parse_time_rejects_garbage() -> None:
    with pytest.raises(AnnotationError, match="bad time"):
        parse_time_ns("soon", T0_NS)


@pytest.mark.parametrize("event", [
    {"type": "time_update", "time": T0_NS + 3 * NS, "timeline": "ros_time"},
    SimpleNamespace(time=T0_NS + 3 * NS, timeline="ros_time"),
    {"time": float(T0_NS + 3 * NS)},  # a float of ns, as the viewer sends it
])
def test_mark_from_viewer_event(recording: Path, event) -> None:
    ev = mark_from_viewer_event(recording, event, tracker="mil", note="from the viewer")
    assert ev.t_ns == T0_NS + 3 * NS
    assert ev.source == "notebook"
    assert load_annotations(recording) == [ev]


def test_mark_from_viewer_event_needs_a_time(recording: Path) -> None:
    with pytest.raises(AnnotationError, match="no time"):
        mark_from_viewer_event(recording, {"type": "selection_change"}, tracker="mil")
    with pytest.raises(AnnotationError, match="timeline 'log_tick'"):
        mark_from_viewer_event(recording, {"time": 5, "timeline": "log_tick"}, tracker="mil")
    with pytest.raises(AnnotationError, match="outside"):
        mark_from_viewer_event(recording, {"time": 5, "timeline": "frame"}, tracker="mil")
    assert not sidecar_path(recording).exists()


def test_viewer_cursor_follows_timeline_time_and_selection(recording: Path) -> None:
    from rerun.notebook import (
        EntitySelectionItem,
        SelectionChangeEvent,
        TimelineChangeEvent,
        TimeUpdateEvent,
    )

    base = {"application_id": "replay", "recording_id": "r", "segment_id": None}
    stamps = [T0_NS + i * NS // 10 for i in range(50)]
    cursor = ViewerCursor(frame_stamps_ns=stamps)
    cursor.update(TimelineChangeEvent(**base, timeline="frame", time=3.0))
    cursor.update(TimeUpdateEvent(**base, time=12.0))
    assert cursor.t_ns() == stamps[12]
    cursor.update(SelectionChangeEvent(**base, items=[EntitySelectionItem("world/mil/estimate")]))
    assert cursor.selected_tracker(["alg1", "mil"]) == "mil"
    cursor.update(TimelineChangeEvent(**base, timeline="ros_time", time=float(stamps[7])))
    ev = cursor.mark(recording, tracker="mil")
    assert ev.t_ns == stamps[7]
    assert load_annotations(recording) == [ev]


# --------------------------------------------------------------------------- suggestions


def test_suggest_finds_jumps_n5_and_rho_spikes() -> None:
    df = make_table(60, fp=[30, 31], rho={45: 0.9})
    df.loc[10:12, "n5"] = 1.0
    found = {(e.note.split(":")[1].split()[0], e.t_ns, e.t_end_ns)
             for e in suggest_table(df, "alg1")}
    t = [T0_NS + i * NS // 10 for i in range(60)]
    assert found == {
        ("estimate", t[30], None),    # jumps onto the FP at 30
        ("estimate", t[32], None),    # and back at 32
        ("chosen", t[10], t[12]),     # n5 = 1 on frames 10..12
        ("min_rho", t[45], None),     # one-frame spike
    }
    assert all(e.kind == Kind.CANDIDATE and e.source == "auto" for e in suggest_table(df, "a"))


def test_suggest_trackers_disagreeing() -> None:
    found = suggest_disagreements({"alg1": make_table(40), "mil": make_table(40, fp=range(5, 9))})
    assert [(e.tracker, e.t_ns, e.t_end_ns) for e in found] == [
        ("*", T0_NS + 5 * NS // 10, T0_NS + 8 * NS // 10)]


def test_suggest_run_is_idempotent(recording: Path, tmp_path: Path) -> None:
    run = write_run(tmp_path / "runs", "run1", {"alg1": make_table(40),
                                                "mil": make_table(40, fp=[20])},
                    recording=recording)
    cands = suggest_run(run)
    assert cands
    assert all(isinstance(c, AnnotationEvent) for c in cands)
    add_annotations(recording, cands, skip_existing=True)
    add_annotations(recording, suggest_run(run), skip_existing=True)
    assert len(load_annotations(recording)) == len(cands)
