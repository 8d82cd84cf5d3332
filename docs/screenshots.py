"""Remake the viewer screenshots in docs/ from a Rerun recording (.rrd) of a replay.

    replay run recordings/03_hard_table_crossing -t alg1 -t fusion --out /tmp/shots
    python docs/screenshots.py /tmp/shots/03_hard_table_crossing/replay.rrd --at 23.1 \
        --out docs/viewer.png --top-out docs/topdown.png

How it works: ``rerun --serve-web`` serves the .rrd and the web viewer, bound to 127.0.0.1 only;
headless Chromium (Debian's ``chromium``, driven by playwright; ``pip install replay[docs]``)
opens the viewer, waits until it has drawn the data, and saves a PNG. The time cursor: the .rrd
is cut at the stamp (every row after it on the ``time`` timeline, seconds since the first scan,
is dropped; see :func:`cut`), so the last frame of the cut is the moment shown and the events
panel lists only what happened until then. The layout plays once without looping (Space
starts it), so the cursor stops on that frame. The viewer is done when two captures 5 s apart match.
``--top-out`` then maximises the top-down world view and saves the second picture. Nothing
leaves the machine: Chromium runs with the network-free flags below and only talks to 127.0.0.1.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections.abc import Iterator
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
HOST = "127.0.0.1"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, proc: subprocess.Popen[bytes], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"rerun --serve-web exited with code {proc.returncode}")
        with contextlib.suppress(OSError), socket.create_connection((HOST, port), 0.2):
            return
        time.sleep(0.2)
    raise SystemExit(f"rerun --serve-web did not listen on {HOST}:{port}")


@contextlib.contextmanager
def serve(rrds: list[Path]) -> Iterator[tuple[str, str]]:
    """``rerun --serve-web`` on ``rrds`` (bound to 127.0.0.1): yields the web and gRPC URLs."""
    grpc, web = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "rerun", "--serve-web", "--bind", HOST, "--port", str(grpc),
           "--web-viewer-port", str(web), *map(str, rrds)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        _wait_port(grpc, proc)
        _wait_port(web, proc)
        yield f"http://{HOST}:{web}/", f"rerun+http://{HOST}:{grpc}/proxy"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def _capture(page: object, below_px: int = 0) -> bytes:
    """A PNG of the page (from ``below_px`` down) through the DevTools protocol: playwright's
    own screenshot waits for web fonts that the offline viewer never gets."""
    import base64

    size = page.viewport_size  # type: ignore[attr-defined]
    params: dict[str, object] = {"format": "png"}
    if below_px:
        params["clip"] = {"x": 0, "y": below_px, "width": size["width"],
                          "height": size["height"] - below_px, "scale": 1}
    cdp = page.context.new_cdp_session(page)  # type: ignore[attr-defined]
    try:
        return base64.b64decode(cdp.send("Page.captureScreenshot", params)["data"])
    finally:
        cdp.detach()


def _settle(page: object, *, min_wait_s: float, max_wait_s: float) -> bytes:
    """Capture every 5 s until two captures are identical: the viewer has loaded and drawn.

    The top bar is left out of the comparison: its latency figure changes all the time.
    """
    t0 = time.monotonic()
    last = b""
    while True:
        time.sleep(5.0)
        png = _capture(page, below_px=TOP_BAR_PX)
        waited = time.monotonic() - t0
        if WATCH_DIR is not None:
            (WATCH_DIR / f"{time.strftime('%H%M%S')}.png").write_bytes(png)
        if (png == last and waited >= min_wait_s) or waited >= max_wait_s:
            return _capture(page)
        last = png


#: Where every capture of :func:`_settle` is saved when set (``--watch DIR``): to follow a slow
#: viewer.
WATCH_DIR: Path | None = None
#: Height of the viewer's top bar, of a view's title row and of the collapsed time panel in CSS
#: pixels.
TOP_BAR_PX = 36
VIEW_TITLE_PX = 28
TIME_PANEL_PX = 30
#: A spot in the event log's empty lower part: a click there focuses the viewer, selects nothing.
FOCUS_SPOT = (0.85, 0.47)


def _trackers(rrd: Path) -> list[str]:
    """The trackers of a replay .rrd, from its ``events/<t>`` entities."""
    from rerun.chunk import RrdReader

    names = set()
    for chunk in RrdReader(rrd).stream():
        parts = str(chunk.entity_path).strip("/").split("/")
        if len(parts) == 2 and parts[0] == "events" and parts[1] != "run":
            names.add(parts[1])
    return sorted(names)


def _rrd_tool(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "rerun", "rrd", *args], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


#: Entities whose whole history a picture shows (plots, the event log, trails); of every other
#: entity only the last ``RECENT_S`` seconds before the cut are kept, which is all the viewer
#: draws at the cursor and keeps the served file small.
HISTORY = ("/metrics/", "/events/", "/world/path/", "/follow/odom/path/")
RECENT_S = 2.0


def cut(rrd: Path, at_s: float, out: Path, drop: set[str]) -> Path:
    """``rrd`` without the rows after ``at_s`` on the ``time`` timeline and without ``drop``;
    entities outside ``HISTORY`` keep only their last ``RECENT_S`` seconds.

    Static rows stay; timed rows without the ``time`` timeline (the run's closing summary) go.
    Rows are filtered one by one: ``rerun rrd split`` copies a chunk whose rows are not in time
    order (the episode events, logged when a run closes) into both halves, and the viewer then
    listed those events twice.
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import Chunk, RrdReader

    from replay.blueprint import TIMELINES
    from replay.rerun_log import APPLICATION_ID

    timeline = TIMELINES[0]
    end = pa.scalar(round(at_s * 1e9) + 1, pa.duration("ns"))
    start = pa.scalar(round((at_s - RECENT_S) * 1e9), pa.duration("ns"))

    def keep(chunk: Chunk) -> list[Chunk]:
        path = str(chunk.entity_path)
        if path in drop:
            return []
        if chunk.is_static:
            return [chunk]
        if timeline not in chunk.timeline_names:
            return []
        batch = chunk.to_record_batch()
        when, kind = batch.column(timeline), batch.schema.field(timeline).type
        mask = pc.less(when, end.cast(kind))
        if not path.startswith(HISTORY):
            mask = pc.and_(mask, pc.greater_equal(when, start.cast(kind)))
        if pc.all(mask).as_py():
            return [chunk]
        rows = batch.filter(mask)
        return Chunk.from_record_batch(rows) if rows.num_rows else []

    RrdReader(rrd).stream().flat_map(keep).write_rrd(
        out, application_id=APPLICATION_ID, recording_id=f"screenshot-{at_s:g}s")
    return out


def prepare(rrd: Path, at_s: float, tmp: Path) -> Path:
    """The .rrd the viewer opens: ``rrd`` up to ``at_s`` (:func:`cut`, without the crops and
    LRF_p images, which no picture shows) merged (``rerun rrd merge``) with the default layout,
    paused."""
    import rerun.blueprint as rrb

    from replay.blueprint import TIMELINES, default_blueprint
    from replay.rerun_log import APPLICATION_ID

    trackers = _trackers(rrd)
    drop = {p for t in trackers for p in (f"/camera/{t}/c_p", f"/camera/{t}/c_tau",
                                          f"/camera/{t}/sample", f"/lrf/{t}/patch")}
    light = cut(rrd, at_s, tmp / "cut.rrd", drop)
    # Thousands of one-row chunks load slowly in the web viewer: compact them.
    _rrd_tool("optimize", "-o", str(tmp / "light.rrd"), str(light))
    light = tmp / "light.rrd"
    # The decision tab under the images: the picture is about why a tracker chose what it did.
    views = default_blueprint(trackers, lower_tab=1).root_container
    bp = rrb.Blueprint(views, rrb.BlueprintPanel(state="collapsed"),
                       rrb.SelectionPanel(state="collapsed"),
                       rrb.TimePanel(state="collapsed", timeline=TIMELINES[0], play_state="paused",
                                     playback_speed=PLAY_SPEED, loop_mode="off"))
    rbl = tmp / "layout.rbl"
    bp.save(APPLICATION_ID, rbl)
    out = tmp / "shot.rrd"
    _rrd_tool("merge", "-o", str(out), str(light), str(rbl))
    return out


#: Playback speed of the run to the end of the cut. The viewer advances the cursor by at most
#: a small step per drawn frame, so a slow software-rendered viewer plays slower than this.
PLAY_SPEED = 10.0


def shoot(rrd: Path, at_s: float, out: Path, *, top_out: Path | None = None, width: int = 1600,
          height: int = 900, load_s: float = 30.0, max_wait_s: float = 600.0) -> list[Path]:
    """Save PNGs of the viewer showing ``rrd`` at ``at_s`` s on the ``time`` timeline.

    ``out`` is the default layout; ``top_out``, when given, the top-down view maximised (the
    same loaded viewer, one more click).
    """
    from playwright.sync_api import sync_playwright

    written = []
    with tempfile.TemporaryDirectory() as tmp:
        shot = prepare(rrd, at_s, Path(tmp))
        with serve([shot]) as (web, grpc), sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.goto(f"{web}?url={urllib.parse.quote(grpc, safe='')}", wait_until="load",
                          timeout=120_000)
                _settle(page, min_wait_s=load_s, max_wait_s=max_wait_s)  # loaded
                # Play: with loop off the cursor runs to the end of the cut and stops there.
                page.mouse.click(FOCUS_SPOT[0] * width, FOCUS_SPOT[1] * height)
                page.keyboard.press("Space")
                time.sleep(at_s / PLAY_SPEED)
                written.append(_save(_settle(page, min_wait_s=10.0, max_wait_s=max_wait_s),
                                     out))
                if top_out is not None:
                    page.mouse.move(MAXIMISE_TOP[0] * width, MAXIMISE_TOP[1] * height)
                    time.sleep(2.0)
                    page.mouse.click(MAXIMISE_TOP[0] * width, MAXIMISE_TOP[1] * height)
                    page.mouse.move(FOCUS_SPOT[0] * width, 0.2 * height)
                    written.append(_save(_settle(page, min_wait_s=10.0,
                                                 max_wait_s=max_wait_s), top_out, square=True))
            finally:
                browser.close()
    return written


#: The maximise button of the lower right pane (the top-down view), as fractions of the page.
MAXIMISE_TOP = (0.987, 0.522)


def _save(png: bytes, out: Path, *, square: bool = False) -> Path:
    """Write ``png``; ``square`` keeps only the centred square of a maximised view's drawing
    area (the top-down window is square; the rest is empty floor)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    if square:
        from PIL import Image

        with Image.open(out) as img:
            w, h = img.size
            top = TOP_BAR_PX + VIEW_TITLE_PX
            side = h - top - TIME_PANEL_PX
            left = (w - side) // 2
            box = img.crop((left, top, left + side, top + side))
        box.save(out, optimize=True)
    return _shrink(out)


def _shrink(png: Path, max_bytes: int = 290_000) -> Path:
    """Re-save as an 8-bit palette PNG when the screenshot is larger than ``max_bytes``."""
    if png.stat().st_size <= max_bytes:
        return png
    from PIL import Image

    with Image.open(png) as img:
        small = img.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT)
        small.save(png, optimize=True)
    return png


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path, help="a replay's Rerun recording")
    ap.add_argument("--at", type=float, required=True,
                    help="time cursor, seconds since the first scan (the time timeline)")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--top-out", type=Path, default=None,
                    help="also save the top-down world view, maximised, here")
    ap.add_argument("--width", type=int, default=1600)
    ap.add_argument("--height", type=int, default=900)
    ap.add_argument("--load-s", type=float, default=30.0,
                    help="wait at least this long for the viewer to load the recording")
    ap.add_argument("--max-wait-s", type=float, default=600.0,
                    help="give up waiting for the viewer to settle after this long")
    ap.add_argument("--watch", type=Path, default=None,
                    help="save every capture taken while waiting for the viewer here")
    args = ap.parse_args(argv)
    global WATCH_DIR
    WATCH_DIR = args.watch
    if WATCH_DIR is not None:
        WATCH_DIR.mkdir(parents=True, exist_ok=True)
    if not args.rrd.is_file():
        print(f"{args.rrd}: no such .rrd file", file=sys.stderr)
        return 2
    for png in shoot(args.rrd, args.at, args.out, top_out=args.top_out, width=args.width,
                     height=args.height, load_s=args.load_s, max_wait_s=args.max_wait_s):
        print(f"{png}: {png.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
