"""The leg classifier: the shipped model, safe loading, manifests, and ``replay train-legs``."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from replay.cli import app
from replay.legs_model import (
    ModelError,
    export_forest,
    load_model,
    manifest_path,
    save_model,
    shipped_model_path,
)
from replay.trackers.leg_features import FEATURE_NAMES, N_FEATURES
from replay.trackers.leg_forest import LegForest

runner = CliRunner()


def write_truth_recording(path: Path) -> Path:
    """A 6 s synthetic walk with truth, no camera (tests/synth.py)."""
    from synth import SynthSpec, write_recording

    return write_recording(path, SynthSpec(images=False)).path


def copy_shipped(tmp_path: Path) -> Path:
    npz = tmp_path / "m.npz"
    shutil.copy(shipped_model_path(), npz)
    shutil.copy(manifest_path(shipped_model_path()), manifest_path(npz))
    return npz


def test_the_shipped_model_is_small_and_described() -> None:
    npz = shipped_model_path()
    assert npz.stat().st_size < 2_000_000
    model = load_model("")
    man = model.manifest
    assert man["feature_names"] == list(FEATURE_NAMES)
    assert man["sklearn_version"]
    assert man["recordings"]
    assert all({"source", "sha256", "frames", "clusters", "legs"} <= set(r)
               for r in man["recordings"])
    held = man["evaluation"]["held_back"]
    assert held["precision"] >= 0.85
    assert held["recall"] >= 0.85
    # read as plain arrays: no pickled objects inside
    with np.load(npz, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_forest_arrays_give_sklearn_probabilities(tmp_path: Path) -> None:
    sklearn = pytest.importorskip("sklearn.ensemble")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, N_FEATURES))
    y = (x[:, 0] + 0.5 * x[:, 3] - x[:, 7] > 0).astype(int)
    rf = sklearn.RandomForestClassifier(n_estimators=7, max_depth=6, random_state=0).fit(x, y)
    forest = LegForest.from_arrays(export_forest(rf), N_FEATURES)
    probe = rng.normal(size=(200, N_FEATURES))
    np.testing.assert_allclose(forest.predict(probe), rf.predict_proba(probe)[:, 1], atol=1e-12)
    out = tmp_path / "f.npz"
    save_model(out, export_forest(rf), {"sklearn_version": "0.0-test", "recordings": []})
    load_model.cache_clear()
    np.testing.assert_allclose(load_model(str(out)).forest.predict(probe), forest.predict(probe))


def test_another_sklearn_version_is_said_clearly(tmp_path: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    pytest.importorskip("sklearn")
    npz = copy_shipped(tmp_path)
    man = json.loads(manifest_path(npz).read_text())
    man["sklearn_version"] = "0.1.0"
    manifest_path(npz).write_text(json.dumps(man))
    load_model.cache_clear()
    with caplog.at_level(logging.WARNING, logger="replay.legs"):
        load_model(str(npz))
    (msg,) = [r.getMessage() for r in caplog.records]
    assert "scikit-learn 0.1.0" in msg
    assert "train-legs" in msg
    assert "\n" not in msg


@pytest.mark.parametrize(("breakage", "expected"), [
    ("not a zip", "not a leg model"),
    ("no manifest", "has no manifest"),
    ("manifest for another model", "does not describe this model"),
    ("manifest not json", "manifest is not JSON"),
    ("pickled array", "not a leg model"),
    ("missing array", "'roots' is missing"),
    ("bad child", "points outside the forest"),
])
def test_wrong_format_is_one_line(tmp_path: Path, breakage: str, expected: str) -> None:
    npz = copy_shipped(tmp_path)
    man = manifest_path(npz)
    arrays = dict(np.load(npz, allow_pickle=False))
    meta = {"sklearn_version": json.loads(man.read_text())["sklearn_version"]}
    if breakage == "not a zip":
        npz.write_bytes(b"hello")
        _rehash(man, npz)
    elif breakage == "no manifest":
        man.unlink()
    elif breakage == "manifest for another model":
        npz.write_bytes(npz.read_bytes() + b"\0")
    elif breakage == "manifest not json":
        man.write_text("{")
    elif breakage == "pickled array":
        arrays["roots"] = np.array([{"x": 1}], dtype=object)
        np.savez(npz, **arrays)
        _rehash(man, npz)
    elif breakage == "missing array":
        del arrays["roots"]
        save_model(npz, arrays, meta)
    elif breakage == "bad child":
        inner = np.flatnonzero(arrays["left"] >= 0)[0]
        arrays["left"][inner] = 10**6
        save_model(npz, arrays, meta)
    load_model.cache_clear()
    with pytest.raises(ModelError, match=expected) as err:
        load_model(str(npz))
    assert "\n" not in str(err.value)
    assert str(tmp_path) in str(err.value)


def _rehash(man: Path, npz: Path) -> None:
    import hashlib

    doc = json.loads(man.read_text())
    doc["npz_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    man.write_text(json.dumps(doc))


def test_a_bad_model_in_the_config_exits_2(tmp_path: Path) -> None:
    rec = write_truth_recording(tmp_path / "r")
    res = runner.invoke(app, ["run", str(rec), "-t", "legs", "--out", str(tmp_path / "runs"),
                              "--set", f'legs.model="{tmp_path / "none.npz"}"'])
    assert res.exit_code == 2
    assert "no such leg model file" in res.output


def test_train_legs_on_a_short_suite(tmp_path: Path) -> None:
    pytest.importorskip("pybullet")
    pytest.importorskip("sklearn")
    out = tmp_path / "m" / "legs.npz"
    res = runner.invoke(app, ["train-legs", "--suite", "paper", "--duration-s", "1.0",
                              "--trees", "3", "--max-depth", "6", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "held back: precision" in res.output
    model = load_model(str(out))
    recs = model.manifest["recordings"]
    # the paper suite's trousers runs: a skirt hides the legs
    assert [r["source"] for r in recs] == [
        f"scenario:paper_trousers_v{v}_s000" for v in ("0.5", "0.9")]
    assert all(r["frames"] == 11 and r["labels"] == "simulator" for r in recs)
    assert model.manifest["forest"]["n_estimators"] == 3


def test_train_legs_on_a_recording_with_truth(tmp_path: Path) -> None:
    pytest.importorskip("sklearn")
    rec = write_truth_recording(tmp_path / "walk")
    out = tmp_path / "m.npz"
    res = runner.invoke(app, ["train-legs", str(rec), "--trees", "3", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "(truth)" in res.output
    (entry,) = load_model(str(out)).manifest["recordings"]
    assert entry["labels"] == "truth"
    assert len(entry["sha256"]) == 64
    assert entry["legs"] > 0


def test_train_legs_bad_input_exits_2(tmp_path: Path) -> None:
    res = runner.invoke(app, ["train-legs", "-o", str(tmp_path / "m.npz")])
    assert res.exit_code == 2
    assert "give recordings" in res.output
    res = runner.invoke(app, ["train-legs", "--suite", "x", "-o", str(tmp_path / "m.npz")])
    assert res.exit_code == 2
    assert "--suite 'x'" in res.output
    res = runner.invoke(app, ["train-legs", "--suite", "hard", "-o", str(tmp_path / "m.pkl")])
    assert res.exit_code == 2
    assert ".npz" in res.output
    res = runner.invoke(app, ["train-legs", str(tmp_path / "nothing.bag"),
                              "-o", str(tmp_path / "m.npz")])
    assert res.exit_code == 2
    assert "nothing.bag" in res.output


def test_train_legs_on_annotated_spans(tmp_path: Path) -> None:
    pytest.importorskip("sklearn")
    from synth import T0_NS, SynthSpec, write_recording

    from replay.annotations import add_annotations, new_event

    ok = write_recording(tmp_path / "ok", SynthSpec(truth=False, images=False)).path
    bad = write_recording(tmp_path / "bad", SynthSpec(truth=False, images=False, seed=1)).path
    ns = 1_000_000_000
    add_annotations(ok, [new_event("legs", "ok", T0_NS + 2 * ns, T0_NS + 6 * ns)])
    add_annotations(bad, [new_event("*", "false_positive", T0_NS + 2 * ns, T0_NS + 6 * ns)])
    out = tmp_path / "m.npz"
    res = runner.invoke(app, ["train-legs", str(ok), str(bad), "--trees", "3", "--holdout", "0",
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    recs = load_model(str(out)).manifest["recordings"]
    assert [r["labels"] for r in recs] == ["annotations", "annotations"]
    # the target's two leg clusters per tracked scan: legs in the ok span, non-legs in the other
    assert recs[0]["legs"] == recs[0]["clusters"] > 10
    assert recs[1]["legs"] == 0
    assert recs[1]["clusters"] > 10
    res = runner.invoke(app, ["train-legs", str(ok), "-o", str(out)])
    assert res.exit_code == 2
    assert "both legs and non-legs" in res.output
