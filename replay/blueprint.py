"""The default Rerun blueprint, built in one place (DESIGN 9).

The layout follows the paper's Fig. 2b: LRF_img beside the camera image, rho below them, and the
event log at the side. Features, error and the decision panel (tables, and bars of truth -
chosen) are tabs beside rho; the top-down world view, the 3D world, the crops and the legend are
tabs under the events.
Entity paths come from ``replay.rerun_log``; this module only arranges views over them.

The top-down view is a 2D view of the robot-centred map ``follow/`` (replay.rerun_follow): the
robot sits at the origin heading up, and a fixed ``FOLLOW_BOUNDS_M`` window of floor around it
keeps the robot, the people, the scan and the estimates at a readable size while it moves. The
trails are the last ``TRAIL_S`` seconds. The free 3D view of ``world/`` stays available as a tab.
The default timeline is ``time``: seconds since the first scan.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

#: The top-down window in the view's axes (metres; x right, y down): 7 m x 7 m of floor, 2 m
#: of it behind the robot.
FOLLOW_BOUNDS_M = ((-3.5, 3.5), (-5.0, 2.0))
#: Length of the trails in the top-down view (s), and in frames on the ``frame`` timeline.
TRAIL_S = 30.0
TRAIL_FRAMES = 300
#: The timelines whose paths are shown as trails, the default first.
TIMELINES = ("time", "ros_time", "frame")


def _recent(timeline: str) -> rr.VisibleTimeRange:
    """The last ``TRAIL_S`` seconds (``TRAIL_FRAMES`` frames) up to the time cursor."""
    start = (rr.TimeRangeBoundary.cursor_relative(seq=-TRAIL_FRAMES) if timeline == "frame"
             else rr.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S))
    return rr.VisibleTimeRange(timeline, start=start,
                               end=rr.TimeRangeBoundary.cursor_relative())


def _always(timeline: str) -> rr.VisibleTimeRange:
    """Everything logged up to the time cursor: turns one point per frame into a path."""
    return rr.VisibleTimeRange(
        timeline,
        start=rr.TimeRangeBoundary.infinite(),
        end=rr.TimeRangeBoundary.cursor_relative(),
    )


def default_blueprint(trackers: Sequence[str], *, live: bool = False,
                      lrf_n: int = 500, lower_tab: int = 0) -> rrb.Blueprint:
    """The default layout for a run of ``trackers`` over an ``lrf_n`` x ``lrf_n`` LRF_img.

    ``lower_tab`` is the tab shown under the images: 0 rho, 1 decision (tables), 2 truth -
    chosen (bars), 3 features, 4 error.

    A live viewer follows the newest frame; a file opens paused at the start for scrubbing.
    The LRF view is framed on LRF_img: search candidates around objects beyond the square
    would otherwise zoom it out.
    """
    ts = list(trackers)
    lrf = rrb.Spatial2DView(
        name="LRF_img",
        origin="lrf",
        # LRF_p images are d x d images of their own: keep them out of the LRF_img space.
        contents=["+ $origin/**", *[f"- $origin/{t}/patch" for t in ts]],
        visual_bounds=rrb.VisualBounds2D(x_range=(0.0, float(lrf_n)), y_range=(0.0, float(lrf_n))),
    )
    camera = rrb.Spatial2DView(name="C_img", origin="camera/image")
    rho = rrb.TimeSeriesView(
        name="rho",
        origin="metrics",
        contents=[
            f"+ $origin/{t}/{leaf}"
            for t in ts
            for leaf in ("rho", "truth_rho", "theta", "sigma_tau", "false_positive")
        ],
        plot_legend=rrb.PlotLegend(corner="LeftTop"),
    )
    features = rrb.TimeSeriesView(
        name="features n1..n7",
        origin="metrics",
        contents=[f"+ $origin/{t}/features" for t in ts],
    )
    error = rrb.TimeSeriesView(
        name="error_m",
        origin="metrics",
        contents=[f"+ $origin/{t}/error_m" for t in ts],
    )
    paths = ["world/path/robot", "world/path/truth", "world/path/others",
             *[f"world/path/{t}" for t in ts]]
    trails: dict[Any, Any] = {p: rrb.VisibleTimeRanges([_always(tl) for tl in TIMELINES])
                              for p in paths}
    world = rrb.Spatial3DView(name="world 3D", origin="world", overrides=dict(trails))
    top = top_down_view(ts)
    decision = rrb.Horizontal(
        *[rrb.TextDocumentView(name=f"{t} decision", origin=f"decision/{t}/table") for t in ts],
        name="decision",
    )
    bars = rrb.Horizontal(
        *[rrb.BarChartView(name=f"{t} truth - chosen, n0..n7",
                           origin=f"decision/{t}/truth_minus_chosen") for t in ts],
        name="truth - chosen",
    )
    crops = rrb.Grid(
        *[
            rrb.Spatial2DView(name=f"{t} {what}", origin=origin)
            for t in ts
            for what, origin in (
                ("LRF_p", f"lrf/{t}/patch"),
                ("C_p", f"camera/{t}/c_p"),
                ("C_tau", f"camera/{t}/c_tau"),
                ("S", f"camera/{t}/sample"),
            )
        ],
        grid_columns=4,
        name="crops",
    )
    # The body names the tracker; DEBUG (a tracker starts, camera re-inits) is noise here.
    events = rrb.TextLogView(
        name="events", origin="events",
        columns=rrb.archetypes.TextLogColumns(text_log_columns=[
            rrb.encodings.TextLogColumn("EntityPath", visible=False),
            rrb.encodings.TextLogColumn("LogLevel"), rrb.encodings.TextLogColumn("Body")]),
        rows=rrb.archetypes.TextLogRows(filter_by_log_level=["INFO", "WARN", "ERROR"]))
    legend = rrb.TextDocumentView(name="legend", origin="legend")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Horizontal(lrf, camera, column_shares=[1.0, 1.2]),
                rrb.Tabs(rho, decision, bars, features, error, active_tab=lower_tab),
                row_shares=[3.0, 2.0],
            ),
            rrb.Vertical(
                events,
                rrb.Tabs(top, world, crops, legend, active_tab=0),
                row_shares=[1.0, 1.0],
            ),
            column_shares=[3.0, 1.6],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINES[0],
                      play_state="following" if live else "paused"),
    )


def top_down_view(trackers: Sequence[str]) -> rrb.Spatial2DView:
    """The robot-centred map from above, a fixed window around the robot (module docstring)."""
    from replay.rerun_follow import PATHS, ROOT

    trails: dict[Any, Any] = {
        p: rrb.VisibleTimeRanges([_recent(tl) for tl in TIMELINES])
        for p in (*PATHS, *[f"{ROOT}/odom/path/{t}" for t in trackers])}
    (x0, x1), (y0, y1) = FOLLOW_BOUNDS_M
    return rrb.Spatial2DView(
        name="top-down (follows the robot)",
        origin=ROOT,
        overrides=trails,
        visual_bounds=rrb.VisualBounds2D(x_range=(x0, x1), y_range=(y0, y1)),
        # dark like LRF_img and the 3D view, whose colours (white robot, grey scan) it shares
        background=rrb.archetypes.Background(kind="SolidColor", color=(24, 24, 24)),
    )
