"""``run --spawn`` against a stand-in viewer on PATH, and the printed command to open a run."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from replay.cli.run import rerun_command
from replay.writers import BagFormat
from tests.bags import BagSpec, tiago_bag

REPO = Path(__file__).resolve().parents[1]
REAL_RERUN = Path(sys.executable).with_name("rerun")


def _viewer_binary() -> Path | None:
    try:
        import rerun_cli
    except ImportError:
        return None
    exe = Path(rerun_cli.__file__).with_name("rerun")
    return exe if exe.is_file() else None


VIEWER = _viewer_binary()

FAKE = """#!{python}
import os, sys
args = sys.argv[1:]
with open(os.environ["FAKE_RERUN_LOG"], "a") as fh:
    fh.write(f"{{os.getpid()}} {{' '.join(args)}}\\n")
port = next((a.split("=", 1)[1] for a in args if a.startswith("--port=")), "9876")
if "--version" in args:
    os.execv({real!r}, [{real!r}, "--version"])
os.execv({real!r}, [{real!r}, "--serve-grpc", "--port", port])
"""


@pytest.mark.skipif(VIEWER is None, reason="no rerun viewer binary (rerun_cli) installed")
def test_spawn_starts_the_viewer_on_path_and_returns(tmp_path: Path) -> None:
    rec = tiago_bag(tmp_path / "walk.mcap", BagFormat.MCAP, BagSpec(duration_s=1.0))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "rerun"
    fake.write_text(FAKE.format(python=sys.executable, real=str(VIEWER)))
    fake.chmod(0o755)
    log = tmp_path / "viewer.log"
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
           "FAKE_RERUN_LOG": str(log), "PYTHONPATH": str(REPO)}
    # Output to files, not pipes: the detached viewer keeps inherited pipes open.
    with open(tmp_path / "out.txt", "w") as out, open(tmp_path / "err.txt", "w") as err:
        try:
            done = subprocess.run(
                [sys.executable, "-m", "replay.cli", "run", str(rec), "-t", "alg1", "--spawn",
                 "--out", str(tmp_path / "runs")], env=env, stdout=out, stderr=err,
                timeout=180, check=False)
        finally:
            _stop_viewers(log)
    stderr = (tmp_path / "err.txt").read_text()
    assert done.returncode == 0, stderr
    assert "spawn() call ignored" not in stderr
    calls = log.read_text().splitlines()
    assert any("--port=" in c for c in calls)  # the SDK started the viewer on PATH
    assert (tmp_path / "runs" / "walk.mcap" / "alg1.parquet").is_file()


def _stop_viewers(log: Path) -> None:
    """End every stand-in viewer the run started (each exec'd into the viewer binary)."""
    for line in log.read_text().splitlines() if log.is_file() else []:
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(line.split()[0]), signal.SIGTERM)


def test_rerun_command_works_without_the_venv_on_path(tmp_path: Path) -> None:
    rrd = tmp_path / "my runs" / "replay.rrd"
    cmd = rerun_command(rrd)
    exe = cmd.split(" ", 1)[0]
    assert Path(exe).is_absolute()
    assert cmd.endswith("'" + str(rrd) + "'")
    if REAL_RERUN.is_file():
        assert exe == str(REAL_RERUN)
    else:
        assert cmd.startswith(f"{sys.executable} -m rerun ")
