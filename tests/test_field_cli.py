"""Field recordings through the CLI: a laser-only ROS 1 bag with hand-clicked people scored by
time with CLEAR MOT; a ROS 2 bag with tf and several people; annotation import and export."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from truth_bags import LASER_X_M, OTHER, T0_NS, TruthBag, person_xy, write_truth_bag
from typer.testing import CliRunner
from user_tracker_env import examples_importable  # noqa: F401  (autouse: examples on sys.path)

from replay.cli import app
from replay.writers import BagFormat

SPEC = "nearest_tracker:NearestObject"




def cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.output


@pytest.fixture(scope="module")
def field_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """leg_tracker/Person messages (pose and id, no header) beside a laser, nothing else."""
    return write_truth_bag(tmp_path_factory.mktemp("field") / "clicked.bag",
                           TruthBag(kind="leg_person", fmt=BagFormat.ROS1, ids=(7, 9)))


def test_info_finds_the_truth(field_bag: Path) -> None:
    code, out = cli("info", str(field_bag))
    assert code == 0, out
    assert "target /annotated_person#7 (leg_tracker/msg/Person: pose.position, id id)" in out
    assert "ids (messages): 7 (20), 9 (20)" in out
    assert "no frame: the scan's frame -> robot frame (no odometry or tf)" in out


def test_laser_only_bag_is_scored_by_time_with_mota(field_bag: Path, tmp_path: Path) -> None:
    code, out = cli("run", str(field_bag), "-t", SPEC, "-t", "alg1", "--log-level", "off",
                    "--out", str(tmp_path))
    assert code == 0, out
    assert "unscored" not in out
    assert "l/L 1.9/1.9 s (mu_basis time: no odometry)" in out
    assert "correct 100%" in out
    assert "CLEAR MOT (target and others, 0.75 m): MOTA" in out
    summary = json.loads((tmp_path / "clicked.bag" / "summary.json").read_text())
    nearest = summary["trackers"]["nearest"]
    assert nearest["paper"]["mu_basis"] == "time"
    # the example tracker reports both people with stable ids: 2 objects x 20 frames, all found
    mot = nearest["clear_mot"]
    assert (mot["objects"], mot["misses"], mot["false_positives"], mot["id_switches"]) == (
        2 * 20, 0, 0, 0)
    assert mot["mota"] == 1 - 0 / 40
    # alg1 reports no person tracks: its estimate is its one hypothesis, the other is missed
    alg1 = summary["trackers"]["alg1"]["clear_mot"]
    assert alg1["misses"] == 20
    assert alg1["mota"] == pytest.approx(1 - 20 / 40)
    code, out = cli("score", str(tmp_path / "clicked.bag"), "--json")
    assert code == 0, out
    doc = json.loads(out)
    rows = {r["tracker"]: r for r in doc["runs"]}
    assert rows["nearest"]["mota"] == 1.0
    assert rows["nearest"]["mu_basis"] == "time"
    assert doc["groups"]["alg1"]["all"]["clear_mot"]["misses"] == 20
    assert doc["groups"]["nearest"]["all"]["mu"] == pytest.approx(0.5 * (1 + 1.9 / 1.9 - 0))
    code, out = cli("score", str(tmp_path / "clicked.bag"))
    assert code == 0
    assert "time" in out
    code, out = cli("report", str(tmp_path / "clicked.bag"), "--out", str(tmp_path / "rep"),
                    "--group-by", "scenario", "--bootstrap", "100")
    assert code == 0, out
    table = (tmp_path / "rep" / "table1.md").read_text()
    basis = next(line for line in table.splitlines() if line.startswith("| mu basis"))
    assert basis.count("time") == 2
    mota = next(line for line in table.splitlines() if line.startswith("| MOTA"))
    assert "0.500" in mota
    assert "1.000" in mota
    assert "Average scored time L, s" in table


def test_ros2_bag_with_tf_keeps_the_distance_basis(tmp_path: Path) -> None:
    bag = write_truth_bag(tmp_path / "people", TruthBag(
        kind="people", fmt=BagFormat.MCAP, ids=(3, 4), frame="laser", tf=True, robot_mps=0.5))
    code, out = cli("info", str(bag))
    assert code == 0
    assert "the scan's frame -> odom through the pose" in out
    code, out = cli("run", str(bag), "-t", SPEC, "--log-level", "off", "--out",
                    str(tmp_path / "runs"))
    assert code == 0, out
    entry = json.loads((tmp_path / "runs" / "people" / "summary.json").read_text())[
        "trackers"]["nearest"]
    assert entry["paper"]["mu_basis"] == "distance"
    # the target walks with the robot: 0.05 m per scan over 19 scans
    assert entry["paper"]["L_m"] == pytest.approx(19 * 0.05)
    assert entry["clear_mot"]["objects"] == 40
    assert entry["clear_mot"]["mota"] == 1.0


def test_truth_target_picks_a_topic_and_id(field_bag: Path, tmp_path: Path) -> None:
    code, out = cli("info", str(field_bag), "--topic", "truth_target=/annotated_person#9")
    assert code == 0
    assert "target /annotated_person#9" in out
    assert "chosen with #9" in out
    code, out = cli("info", str(field_bag), "--topic", "truth_target=/scan")
    assert code == 2  # the scan cannot be both: no scan is left, and info says why
    assert "carries no pose or position" in out


def test_annotate_import_export(field_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / "copy.bag"
    shutil.copyfile(field_bag, bag)
    ox, oy = person_xy(OTHER)
    csv_in = tmp_path / "people.csv"
    # the "target" clicked on the other person, seconds from the start, no frame
    csv_in.write_text("stamp,x,y,id\n" + "".join(f"{k * 0.1:.1f},{ox},{oy},3\n"
                                                 for k in range(20)))
    code, out = cli("annotate", "import", str(bag), str(csv_in))
    assert code == 0, out
    assert "20 truth points (seconds from the start, 0.00 to 1.90 s; ids: 3)" in out
    code, out = cli("info", str(bag), "--json")
    truth = json.loads(out)["truth"]
    assert truth["source"] == "sidecar"
    assert truth["target_id"] == "3"
    assert truth["frames_with_truth"] == 20
    code, out = cli("run", str(bag), "-t", SPEC, "--log-level", "off", "--out", str(tmp_path))
    assert code == 2  # the run folder tmp_path/copy.bag would be the recording itself
    assert "is the recording itself" in out
    code, out = cli("run", str(bag), "-t", SPEC, "--log-level", "off", "--out",
                    str(tmp_path / "runs"))
    assert code == 0
    assert "FP 100%" in out
    df = __import__("pandas").read_parquet(tmp_path / "runs" / "copy.bag" / "nearest.parquet")
    assert df["truth_x_m"].iloc[0] == pytest.approx(ox + LASER_X_M)
    # export: every truth point, absolute ns; importing it again gives the same points
    out_csv = tmp_path / "out.csv"
    code, out = cli("annotate", "export", str(bag), "-o", str(out_csv))
    assert code == 0
    assert "20 rows" in out
    lines = out_csv.read_text().splitlines()
    assert lines[0].startswith("record,id,tracker,kind,t_ns")
    assert lines[1].startswith(f"truth,,,,{T0_NS + 1},")  # the first message's log time
    side = bag.with_name(bag.name + ".annotations.json")
    before = json.loads(side.read_text())["truth"]["points"]
    code, out = cli("annotate", "import", str(bag), str(out_csv))
    assert code == 0
    assert "(nanoseconds" in out
    assert json.loads(side.read_text())["truth"]["points"] == before
    assert side.with_name(side.name + ".bak").is_file()
    # an annotation added later keeps the truth
    code, out = cli("annotate", "add", str(bag), "-t", "nearest", "--at", "1.0")
    assert code == 0, out
    assert json.loads(side.read_text())["truth"]["points"] == before


def test_import_keeps_the_safety_rules(field_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / "copy.bag"
    shutil.copyfile(field_bag, bag)
    good = tmp_path / "t.json"
    good.write_text(json.dumps([{"t_ns": T0_NS, "x": 1.0, "y": 0.0}]))
    assert cli("annotate", "import", str(bag), str(good))[0] == 0
    side = bag.with_name(bag.name + ".annotations.json")
    other = write_truth_bag(tmp_path / "other.bag", TruthBag(duration_s=1.0))
    shutil.copyfile(other, bag)  # the recording changed under its sidecar
    code, out = cli("annotate", "import", str(bag), str(good))
    assert code == 2
    assert "does not match the recording" in out
    assert cli("annotate", "import", str(bag), str(good), "--force")[0] == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("stamp,x\n1,2\n")
    text = side.read_text()
    code, out = cli("annotate", "import", str(bag), str(bad))
    assert code == 2
    assert "bad.csv" in out
    assert "needs a stamp, x and y" in out
    assert side.read_text() == text  # nothing written
    side.write_text(text.replace('"points"', '"pts"'))
    code, out = cli("annotate", "import", str(bag), str(good))
    assert code == 2
    assert "'truth' must be an object with a 'points' list" in out
    code, out = cli("annotate", "export", str(tmp_path / "none.bag"), "-o", str(tmp_path / "x"))
    assert code == 2
    assert "no annotation file" in out
