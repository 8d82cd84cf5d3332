"""Frame classes, the paper's run-end rule and the continuous metrics, against hand arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from runs_synth import NS, T0_NS, make_table

from replay.annotations import AnnotationEvent, Kind
from replay.config import ScoringConfig
from replay.scoring import classify_frame, classify_table, mu, score_run

CFG = ScoringConfig()  # fp_radius_m 0.75, lost_timeout_s 2.0
STEP_M = 0.5 * 0.1  # 0.5 m/s at 10 Hz
NONE = np.zeros((0, 2))


def ev(kind: str, first: int, last: int | None = None, tracker: str = "mil",
       eid: str = "") -> AnnotationEvent:
    """An event over frames first..last of a make_table() table (10 Hz from T0_NS)."""
    t = T0_NS + first * NS // 10
    t_end = None if last is None else T0_NS + last * NS // 10
    return AnnotationEvent(eid or f"{kind}-{first}", tracker, Kind(kind), t, t_end, "", "cli", "")


@pytest.mark.parametrize(("est", "truth", "others", "expected"), [
    ((1.0, 0.0), (1.5, 0.0), NONE, ("correct", 0.5)),
    ((1.0, 0.0), (1.75, 0.0), NONE, ("correct", 0.75)),          # on the radius is correct
    ((1.0, 0.0), (1.8, 0.0), NONE, ("false_positive", 0.8)),
    ((1.0, 0.0), (1.5, 0.0), np.array([[1.2, 0.0]]), ("false_positive", 0.5)),  # identity switch
    ((1.0, 0.0), (1.5, 0.0), np.array([[0.5, 0.0]]), ("correct", 0.5)),  # equally near: correct
    (None, (1.5, 0.0), NONE, ("lost", math.nan)),
    ((math.nan, math.nan), (1.5, 0.0), NONE, ("lost", math.nan)),
    ((1.0, 0.0), None, NONE, ("unscored", math.nan)),
    (None, None, NONE, ("unscored", math.nan)),
])
def test_classify_frame(est, truth, others, expected) -> None:
    cls, err = classify_frame(est, truth, others, 0.75)
    assert cls == expected[0]
    assert err == pytest.approx(expected[1], nan_ok=True)


def test_classify_table_matches_classify_frame() -> None:
    df = make_table(30, lost=[3, 4], fp=[10], others={5: (1.0 + 5 * STEP_M, 0.12), 6: (9.0, 9.0)})
    out = classify_table(df, CFG)
    for row in out.itertuples():
        others = np.column_stack([row.others_x_m, row.others_y_m]) if len(row.others_x_m) else NONE
        est = (row.odom_x_m, row.odom_y_m)
        cls, err = classify_frame(est, (row.truth_x_m, row.truth_y_m), others, 0.75)
        assert row.frame_class == cls
        assert row.error_m == pytest.approx(err, nan_ok=True)
    assert list(out.frame_class[[3, 5, 6, 10]]) == ["lost", "false_positive", "correct",
                                                   "false_positive"]


def test_full_run_without_problems() -> None:
    s = score_run(make_table(100), CFG, tracker="mil")
    assert s.scored
    assert s.source == "truth"
    assert s.paper["ended_by"] == "end"
    assert s.paper["l_m"] == pytest.approx(99 * STEP_M)
    assert s.paper["L_m"] == pytest.approx(99 * STEP_M)
    assert s.paper["fp"] == 0
    assert s.paper["end_stamp_ns"] == T0_NS + 99 * NS // 10


def test_fp_on_first_frame_ends_the_run_at_once() -> None:
    s = score_run(make_table(100, fp=[0]), CFG)
    assert s.paper["ended_by"] == "false_positive"
    assert s.paper["l_m"] == 0.0
    assert s.paper["robot_m"] == 0.0
    assert s.paper["fp"] == 1
    assert mu([s.paper])["mu"] == pytest.approx(0.5 * (1 + 0 / (99 * STEP_M) - 1 / 1))


@pytest.mark.parametrize(("frames", "ended_by"), [
    (20, "end"),   # lost for 19 frame gaps = 1.9 s: under the 2 s timeout
    (21, "end"),   # exactly 2.0 s is not longer than the timeout
    (22, "lost"),  # 2.1 s: over
])
def test_lost_streak_around_the_timeout(frames: int, ended_by: str) -> None:
    s = score_run(make_table(100, lost=range(40, 40 + frames)), CFG)
    assert s.paper["ended_by"] == ended_by
    if ended_by == "lost":
        assert s.paper["l_m"] == pytest.approx(40 * STEP_M)  # ends at the start of the streak
        assert s.paper["end_stamp_ns"] == T0_NS + 40 * NS // 10
        assert s.paper["fp"] == 0
    else:
        assert s.paper["l_m"] == pytest.approx(99 * STEP_M)


def test_first_of_fp_and_long_lost_wins() -> None:
    s = score_run(make_table(100, lost=range(10, 40), fp=[60]), CFG)
    assert (s.paper["ended_by"], s.paper["l_m"]) == ("lost", pytest.approx(10 * STEP_M))
    s = score_run(make_table(100, lost=range(70, 99), fp=[60]), CFG)
    assert (s.paper["ended_by"], s.paper["l_m"]) == ("false_positive", pytest.approx(60 * STEP_M))


def test_no_truth_is_unscored_not_perfect() -> None:
    s = score_run(make_table(100, truth=False), CFG, tracker="mil")
    assert not s.scored
    assert s.source == "none"
    assert s.paper["fp"] is None
    assert s.paper["l_m"] is None
    assert s.note == "no truth and no annotations"  # why; "unscored" is said by s.scored
    perfect = score_run(make_table(100), CFG).paper
    agg = mu([{**s.paper, "scored": False}, perfect])
    assert (agg["N"], agg["unscored"], agg["mu"]) == (1, 1, 1.0)
    assert "1 unscored" in agg["note"]
    assert mu([{**s.paper, "scored": False}])["mu"] is None


def test_annotations_only_use_robot_odometry() -> None:
    df = make_table(100, truth=False)
    s = score_run(df, CFG, tracker="mil", annotations=[ev("false_positive", 30, 35)])
    assert s.scored
    assert s.source == "annotations"
    assert s.paper["ended_by"] == "false_positive"
    assert s.paper["end_stamp_ns"] == T0_NS + 30 * NS // 10
    assert s.paper["l_m"] == pytest.approx(30 * STEP_M)   # the robot moves like the target here
    assert s.paper["L_m"] == pytest.approx(99 * STEP_M)
    assert s.continuous["fp_episodes"] == 1
    assert s.continuous["share_false_positive"] == pytest.approx(6 / 100)
    assert math.isnan(s.continuous["precision_0_5m"])  # no truth: no errors


def test_annotations_for_another_tracker_do_not_score() -> None:
    s = score_run(make_table(50, truth=False), CFG, tracker="alg1",
                  annotations=[ev("false_positive", 3, 5, tracker="mil"), ev("note", 1)])
    assert not s.scored


def test_ok_overrides_false_positive_on_truth_free_frames() -> None:
    df = make_table(100, truth=False)
    anns = [ev("false_positive", 30, 35), ev("ok", 30, 35, eid="fixed"), ev("ok", 0, 99, "*")]
    s = score_run(df, CFG, tracker="mil", annotations=anns)
    assert s.paper["ended_by"] == "end"
    assert s.paper["fp"] == 0
    assert s.continuous["share_correct"] == 1.0


def test_point_annotation_marks_the_nearest_frame() -> None:
    e = AnnotationEvent("p", "mil", Kind.FALSE_POSITIVE, T0_NS + 4_260_000_000, None, "", "cli", "")
    s = score_run(make_table(100, truth=False), CFG, tracker="mil", annotations=[e])
    assert s.paper["end_stamp_ns"] == T0_NS + 43 * NS // 10  # 4.26 s -> frame 43 (4.3 s)


def test_truth_and_annotations_disagreeing_lists_each_place() -> None:
    df = make_table(100, fp=[50, 51, 52], lost=range(80, 83))
    anns = [
        ev("false_positive", 20, None, eid="a-fp-on-correct"),  # truth: correct
        ev("ok", 49, 53, eid="b-ok-over-fp"),                    # truth: 3 FP frames
        ev("lost", 80, 82, eid="c-agrees"),                      # truth: lost, agrees
    ]
    df2 = make_table(100, fp=[50, 51, 52, 90])
    s = score_run(df, CFG, tracker="mil", annotations=anns)
    assert s.source == "truth+annotations"
    assert s.paper["ended_by"] == "false_positive"  # truth decides truth frames
    assert s.paper["end_stamp_ns"] == T0_NS + 50 * NS // 10
    got = [(d["annotation_id"], d["annotation"], d["truth"], d["frames"]) for d in s.disagreements]
    assert got == [("a-fp-on-correct", "false_positive", "correct", 1),
                   ("b-ok-over-fp", "ok", "false_positive", 3)]
    # A truth FP episode that no annotation touches is a disagreement too.
    s2 = score_run(df2, CFG, tracker="mil", annotations=anns[:2])
    unannotated = [d for d in s2.disagreements if d["annotation_id"] is None]
    assert [(d["t_ns"], d["truth"]) for d in unannotated] == [(T0_NS + 9 * NS, "false_positive")]


def test_continuous_metrics_arithmetic() -> None:
    s = score_run(make_table(100, fp=[50, 51, 52], lost=range(70, 75)), CFG)
    c = s.continuous
    assert c["share_correct"] == pytest.approx(92 / 100)
    assert c["share_false_positive"] == pytest.approx(3 / 100)
    assert c["share_lost"] == pytest.approx(5 / 100)
    assert c["fp_episodes"] == 1
    assert c["fp_episodes_per_min"] == pytest.approx(1 / (9.9 / 60))
    assert c["precision_0_3m"] == pytest.approx(92 / 95)  # correct estimates are 0.1 m off
    assert c["precision_0_75m"] == pytest.approx(92 / 95)
    assert c["median_error_correct_m"] == pytest.approx(0.1)
    assert c["longest_lock_s"] == pytest.approx(4.9)       # frames 0..49
    assert c["longest_lock_m"] == pytest.approx(49 * STEP_M)
    assert c["reacquisitions"] == 2                        # after frame 52 and after frame 74
    assert c["median_time_to_reacquire_s"] == pytest.approx((0.3 + 0.5) / 2)
    assert c["robot_m_to_first_fp"] == pytest.approx(50 * STEP_M)


def test_empty_table_is_unscored() -> None:
    assert not score_run(make_table(0), CFG).scored


def test_to_dict_is_json_safe() -> None:
    import json

    d = score_run(make_table(20, truth=False), CFG, annotations=[ev("ok", 0, 19)]).to_dict()
    json.dumps(d, allow_nan=False)
    assert d["continuous"]["precision_0_5m"] is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(["ok", "lost", "fp", "none"]), min_size=1, max_size=60))
def test_paper_values_are_consistent(kinds: list[str]) -> None:
    """Any class sequence: 0 <= l <= L, fp matches ended_by, the end is where the rule says."""
    lost = [i for i, k in enumerate(kinds) if k == "lost"]
    fp = [i for i, k in enumerate(kinds) if k == "fp"]
    df = make_table(len(kinds), lost=lost, fp=fp)
    no_truth = [i for i, k in enumerate(kinds) if k == "none"]
    df.loc[no_truth, ["truth_x_m", "truth_y_m"]] = np.nan
    s = score_run(df, CFG)
    if len(no_truth) == len(kinds):
        assert not s.scored
        return
    p = s.paper
    assert 0.0 <= p["l_m"] <= p["L_m"] + 1e-9
    assert p["fp"] == int(p["ended_by"] == "false_positive")
    end = (p["end_stamp_ns"] - T0_NS) * 10 // NS
    if p["ended_by"] == "false_positive":
        assert end == fp[0]
    if p["ended_by"] == "end":
        assert end == len(kinds) - 1
        assert not fp
    m = mu([p])["mu"]
    assert m is None or 0.0 <= m <= 1.0
