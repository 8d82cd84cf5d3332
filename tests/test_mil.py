"""The MIL baseline on LRF_img (DESIGN 6): same initialisation as alg1, lost for good on failure."""

from __future__ import annotations

import numpy as np
import pytest
from person_frames import Scene, make_frames, truth_in_laser

from replay.config import Alg1Config, MilConfig
from replay.rig import load_profile
from replay.trackers import Event, State, TrackStep, create
from replay.trackers.camera import SafeMil
from replay.types import Frame

RIG = load_profile("tiago-webcam")


def run(name: str, frames: list[Frame], cfg: object) -> list[TrackStep]:
    t = create(name)
    t.reset(RIG, cfg)
    return [t.step(f) for f in frames]


@pytest.fixture(scope="module")
def walking() -> list[Frame]:
    return make_frames(Scene(n_frames=20, images=False))


def test_initialises_at_alg1s_psi(walking: list[Frame]) -> None:
    mil = run("mil", walking[:1], MilConfig())[0]
    alg1 = run("alg1", walking[:1], Alg1Config())[0]
    assert mil.state == State.TRACKING
    assert mil.events == (Event.INIT,)
    assert mil.target_px == alg1.target_px
    assert mil.target_xy_m == pytest.approx(alg1.target_xy_m)
    assert mil.target_px is not None
    row, col = mil.target_px
    assert mil.lrf_box is not None
    assert mil.lrf_box.as_xywh() == (col - 75 // 2, row - 75 // 2, 75, 75)
    assert np.isnan(mil.min_rho)
    assert mil.candidates_px.shape == (0, 2)


def test_follows_the_synthetic_person(walking: list[Frame]) -> None:
    steps = run("mil", walking, MilConfig())
    assert [s.state for s in steps] == [State.TRACKING] * len(walking)
    for frame, s in zip(walking, steps, strict=True):
        assert s.target_xy_m is not None
        assert np.hypot(*(np.array(s.target_xy_m) - truth_in_laser(frame, RIG))) < 0.6
        assert s.lrf_box is not None
        # The output is the box centre: pixel x + (w - 1) / 2 in LRF_img, 1 cm per pixel.
        cx, cy = s.lrf_box.x + (s.lrf_box.w - 1) / 2, s.lrf_box.y + (s.lrf_box.h - 1) / 2
        assert s.target_xy_m == pytest.approx(((cy - 250) * 0.01, (cx - 250) * 0.01))


def test_update_failure_is_lost_for_good(walking: list[Frame],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    t = create("mil")
    t.reset(RIG, MilConfig())
    assert t.step(walking[0]).state == State.TRACKING
    monkeypatch.setattr(SafeMil, "update", lambda self, image: None)
    lost = t.step(walking[1])
    assert lost.state == State.LOST
    assert lost.events == (Event.LOST,)
    assert lost.target_xy_m is None
    monkeypatch.undo()
    later = [t.step(f) for f in walking[2:5]]
    assert [s.state for s in later] == [State.LOST] * 3
    assert all(s.events == () for s in later)


def test_refused_init_retries(walking: list[Frame], monkeypatch: pytest.MonkeyPatch) -> None:
    t = create("mil")
    t.reset(RIG, MilConfig())
    monkeypatch.setattr(SafeMil, "start", lambda self, image, box: False)
    assert t.step(walking[0]).state == State.INIT
    monkeypatch.undo()
    assert t.step(walking[1]).events == (Event.INIT,)


def test_wrong_config_type_is_a_config_error() -> None:
    from replay.errors import ConfigError

    with pytest.raises(ConfigError):
        create("mil").reset(RIG, Alg1Config())
    with pytest.raises(ConfigError):
        create("alg1").reset(RIG, MilConfig())
