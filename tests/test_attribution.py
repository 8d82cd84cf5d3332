"""Failure attribution on synthetic per-frame tables: one case per cause, written out."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd
import pytest

from replay.attribution import (
    CAUSES,
    cause_counts,
    episodes,
    merge_spans,
    raw_episodes,
    tipping_terms,
)
from replay.config import ScoringConfig
from replay.scoring import score_run

NAN = math.nan
PERIOD_NS = 100_000_000  # 10 Hz


def _terms(prefix: str, terms: list[float] | None) -> dict[str, float]:
    vals = terms if terms is not None else [NAN] * 8
    out = {f"{prefix}_rho": sum(vals) if terms is not None else NAN}
    out.update({f"{prefix}_n{i}": v for i, v in enumerate(vals)})
    return out


CHOSEN = [5.0, 0, 0, 0, 0, 0, 0, 0]
TRUTH = [2.0, 0, 0, 0, 0, 0, 0, 0]


def _row(i: int, cls: str, *, state: str = "tracking", chosen: list[float] | None = CHOSEN,
         truth: list[float] | None = TRUTH, **extra: Any) -> dict[str, Any]:
    est = cls in ("correct", "false_positive")
    row: dict[str, Any] = {
        "frame": i, "stamp_ns": 1_000_000_000 + i * PERIOD_NS, "state": state,
        "frame_class": cls, "target_x_m": 1.0 if est else NAN, "target_y_m": 0.0 if est else NAN,
        "min_rho": sum(chosen) if chosen is not None else NAN,
        "camera_used": True, "has_c_p": True, "has_c_tau": True, "truth_returns": 12,
        "truth_in_gate": NAN,
        **_terms("chosen", chosen),
        **_terms("truth", truth),
    }
    row.update(extra)
    return row


def _table(rows: list[dict[str, Any]]) -> pd.DataFrame:
    return pd.DataFrame(rows)


def _good(n: int, start: int = 0) -> list[dict[str, Any]]:
    return [_row(start + i, "correct") for i in range(n)]


def test_scoring_names_the_terms_that_tipped_it() -> None:
    # chosen: n0 = 5; truth: n0 = 14.1, n6 = 0.3, n7 = 0.1 -> truth rho 14.5 > 5.
    fp = _row(3, "false_positive", chosen=[5, 0, 0, 0, 0, 0, 0, 0],
              truth=[14.1, 0, 0, 0, 0, 0, 0.3, 0.1])
    eps = episodes(_table([*_good(3), fp, *_good(3, 4)]))
    assert [(e.kind, e.cause) for e in eps] == [("false_positive", "scoring")]
    assert eps[0].detail == "n0 +9.1, camera +0.4"
    assert (eps[0].start_frame, eps[0].end_frame, eps[0].frames) == (3, 3, 1)
    assert eps[0].duration_s == pytest.approx(0.1)  # until the next frame


def test_search_when_the_truth_scored_better() -> None:
    fp = _row(3, "false_positive", chosen=[9, 1, 0, 0, 0, 0, 0, 0],
              truth=[3, 0, 0, 0, 0, 0, 0, 0])
    (e,) = episodes(_table([*_good(3), fp, *_good(2, 4)]))
    assert e.cause == "search"
    assert e.detail.startswith("rho truth 3.0 vs chosen 10.0")


def test_camera_when_blind_and_the_margin_is_small() -> None:
    # truth rho 6 vs chosen 5: worse by 1 < camera_margin 3, and the camera had no C_tau.
    fp = _row(3, "false_positive", chosen=[5, 0, 0, 0, 0, 0, 0, 0],
              truth=[6, 0, 0, 0, 0, 0, 0, 0], has_c_tau=False)
    (e,) = episodes(_table([*_good(3), fp, *_good(2, 4)]))
    assert e.cause == "camera"
    assert e.detail.startswith("no C_tau")
    # A large margin is the objective's doing even with a blind camera: 5 + 3 <= 9.
    fp_far = _row(3, "false_positive", chosen=[5, 0, 0, 0, 0, 0, 0, 0],
                  truth=[9, 0, 0, 0, 0, 0, 0, 0], has_c_p=False)
    (e2,) = episodes(_table([*_good(3), fp_far, *_good(2, 4)]))
    assert (e2.cause, e2.detail) == ("scoring", "n0 +4.0")


def test_gate_when_the_gate_excluded_the_truth() -> None:
    fp = _row(3, "false_positive", truth_in_gate=0.0)
    (e,) = episodes(_table([*_good(3), fp, *_good(2, 4)]))
    assert e.cause == "gate"


def test_occlusion_when_the_scan_did_not_see_the_truth() -> None:
    lost = [_row(3 + i, "lost", state="searching", truth_returns=1) for i in range(4)]
    (e,) = episodes(_table([*_good(3), *lost, *_good(2, 7)]))
    assert (e.kind, e.cause, e.frames) == ("lost", "occlusion", 4)
    assert e.detail == "1 scan returns near the truth"


def test_init_when_the_first_estimate_is_wrong() -> None:
    rows = [_row(0, "lost", state="init"), _row(1, "false_positive"),
            _row(2, "false_positive"), *_good(3, 3)]
    eps = episodes(_table(rows))
    assert [(e.kind, e.cause) for e in eps] == [("lost", "init"), ("false_positive", "init")]


def test_losses_compare_with_theta() -> None:
    # Rejected argmin rho 40; truth 20 would have passed theta = 34: search.
    lost = _row(3, "lost", state="searching", chosen=[37, 3, 0, 0, 0, 0, 0, 0],
                truth=[18, 2, 0, 0, 0, 0, 0, 0])
    (e,) = episodes(_table([*_good(3), lost, *_good(2, 4)]), theta=34.0)
    assert e.cause == "search"
    # Truth 37 + 2 = 39 < 40 but over theta: the objective rejected the person too.
    lost2 = _row(3, "lost", state="searching", chosen=[37, 3, 0, 0, 0, 0, 0, 0],
                 truth=[37, 0, 2, 0, 0, 0, 0, 0])
    (e2,) = episodes(_table([*_good(3), lost2, *_good(2, 4)]), theta=34.0)
    assert (e2.cause, e2.detail) == ("scoring", "n0 37.0, n2 2.0")


def _tracked(i: int, cls: str, hyps: dict[int, tuple[float, float]], target: int = 0,
             **extra: Any) -> dict[str, Any]:
    """A row of a tracker that reports its person tracks; the truth walks at (i * 0.1, 0)."""
    ids = sorted(hyps)
    return _row(i, cls, truth_x_m=i * 0.1, truth_y_m=0.0, hyp_id=ids,
                hyp_x_m=[hyps[k][0] for k in ids], hyp_y_m=[hyps[k][1] for k in ids],
                hyp_target=[k == target for k in ids], **extra)


def test_a_loss_says_which_of_the_trackers_own_tracks_held_the_person() -> None:
    # The target (track 0) follows the truth to frame 3; track 4 is born at frame 3 on the
    # person, 0.5 m from the target (a turn's step), and holds the person while the target
    # coasts straight on: the loss at frame 5 says so.
    rows = [_tracked(i, "correct", {0: (i * 0.1, 0.0)}) for i in range(3)]
    rows.append(_tracked(3, "correct", {0: (0.3, 0.0), 4: (0.3, 0.5)}))
    rows.append(_tracked(4, "correct", {0: (0.4, 0.0), 4: (0.4, 0.1)}))
    rows += [_tracked(i, "lost", {0: (i * 0.1, 0.6), 4: (i * 0.1, 0.05)}, state="occluded")
             for i in (5, 6, 7)]
    (e,) = episodes(_table(rows))
    assert e.kind == "lost"
    assert e.detail.endswith("; the person held by track 4, born 0.2 s before, 0.50 m from the "
                             "target")
    # the target nearest the truth, or no track near it: nothing is said
    near = [_tracked(i, "lost", {0: (i * 0.1, 0.1), 4: (i * 0.1, 0.2)}, state="occluded")
            for i in (5, 6, 7)]
    far = [_tracked(i, "lost", {0: (i * 0.1, 0.9), 4: (i * 0.1, 0.5)}, state="occluded")
           for i in (5, 6, 7)]
    for lost in (near, far):
        (e,) = episodes(_table([*rows[:5], *lost]))
        assert "held by" not in e.detail
    # an occlusion is an occlusion: the scan did not see the person, whoever is near
    hidden = [{**r, "truth_returns": 0} for r in rows[5:]]
    (e,) = episodes(_table([*rows[:5], *hidden]))
    assert (e.cause, "held by" in e.detail) == ("occlusion", False)


def test_trackers_without_rho_end_in_scoring() -> None:
    fp = _row(3, "false_positive", chosen=None, truth=None)
    (e,) = episodes(_table([*_good(3), fp, *_good(2, 4)]))
    assert e.cause == "scoring"
    assert "no rho" in e.detail


def test_flicker_merges_into_one_episode() -> None:
    # lost 3-4, correct 5, lost 6, correct 7-8, lost 9: gaps 0.2 s and 0.3 s.
    classes = ["correct"] * 3 + ["lost", "lost", "correct", "lost", "correct", "correct",
                                 "lost"] + ["correct"] * 10
    rows = [_row(i, c, state="searching" if c == "lost" else "tracking")
            for i, c in enumerate(classes)]
    merged = episodes(_table(rows), merge_gap_s=0.5)
    assert len(merged) == 1
    e = merged[0]
    assert (e.start_frame, e.end_frame, e.frames, e.merged) == (3, 9, 4, 3)
    assert e.duration_s == pytest.approx((10 - 3) * 0.1)
    assert "3 flickers merged" in e.text("alg1")
    assert len(episodes(_table(rows), merge_gap_s=0.25)) == 2  # 0.2 s joins, 0.3 s does not
    assert len(episodes(_table(rows), merge_gap_s=0.0)) == 3


def test_unscored_frames_neither_break_nor_extend() -> None:
    assert raw_episodes(["lost", "unscored", "lost", "correct", "lost"], "lost") == [
        (0, 2), (4, 4)]
    assert merge_spans([(0, 1), (3, 3)], [0, 10, 20, 30], 0.0) == [(0, 1, 1), (3, 3, 1)]


def test_tipping_terms_largest_first_positive_only() -> None:
    import numpy as np

    truth = np.array([10, 0, 3, 0, 0, 0, 1, 1.0])
    chosen = np.array([1, 1, 0, 0, 0, 0, 0, 0.0])
    assert tipping_terms(truth, chosen) == "n0 +9.0, n2 +3.0, camera +2.0"


def test_cause_counts_and_score_run_carry_the_episodes() -> None:
    fp = _row(3, "false_positive", chosen=[5, 0, 0, 0, 0, 0, 0, 0],
              truth=[14.1, 0, 0, 0, 0, 0, 0.3, 0.1])
    rows = [*_good(3), fp, *_good(3, 4)]
    for r in rows:
        r.update(truth_x_m=float(r["frame"]), truth_y_m=0.0, odom_x_m=NAN, odom_y_m=NAN,
                 error_m=0.1 if r["frame_class"] == "correct" else 2.0)
    counts = cause_counts(episodes(_table(rows)))
    assert counts["false_positive"] == {**dict.fromkeys(CAUSES, 0), "scoring": 1}
    assert sum(counts["lost"].values()) == 0
    s = score_run(_table(rows), ScoringConfig())
    assert [(e["kind"], e["cause"], e["detail"]) for e in s.episodes] == [
        ("false_positive", "scoring", "n0 +9.1, camera +0.4")]
