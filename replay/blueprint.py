"""The default Rerun blueprint, built in one place (DESIGN 9).

The layout follows the paper's Fig. 2b: LRF_img beside the camera image, rho below them, and the
event log at the side. Features, error and the decision panel are tabs beside rho; the top-down
world view, the 3D world, the crops and the legend are tabs under the events.
Entity paths come from ``replay.rerun_log``; this module only arranges views over them.

The top-down view looks straight down on the odom plane (+x right, +y up) from ``TOP_HEIGHT_M``
and follows the robot (its eye tracks ``world/robot``), so the robot, the people, the scan and the
estimates keep a readable size. It is a 3D view with a fixed top-down eye rather than a 2D view
because every ``world/`` entity is 3D (trackers may add ``world/<t>/gate`` and
``world/<t>/tracks`` in any spatial archetype); the free 3D view stays available as a tab.
The default timeline is ``time``: seconds since the first scan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

#: Height of the top-down eye above the odom plane: about 8 m x 6 m of floor in view.
TOP_HEIGHT_M = 7.0
#: The timelines whose paths are shown as trails, the default first.
TIMELINES = ("time", "ros_time", "frame")


def _always(timeline: str) -> rr.VisibleTimeRange:
    """Everything logged up to the time cursor: turns one point per frame into a path."""
    return rr.VisibleTimeRange(
        timeline,
        start=rr.TimeRangeBoundary.infinite(),
        end=rr.TimeRangeBoundary.cursor_relative(),
    )


def default_blueprint(trackers: Sequence[str], *, live: bool = False,
                      lrf_n: int = 500) -> rrb.Blueprint:
    """The default layout for a run of ``trackers`` over an ``lrf_n`` x ``lrf_n`` LRF_img.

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
    top = top_down_view(ts, overrides=trails)
    decision = rrb.Grid(
        *[rrb.TextDocumentView(name=f"{t} decision", origin=f"decision/{t}/table") for t in ts],
        *[rrb.BarChartView(name=f"{t} truth - chosen, n0..n7",
                           origin=f"decision/{t}/truth_minus_chosen") for t in ts],
        grid_columns=max(1, len(ts)),
        name="decision",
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
    events = rrb.TextLogView(name="events", origin="events")
    legend = rrb.TextDocumentView(name="legend", origin="legend")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Horizontal(lrf, camera, column_shares=[1.0, 1.2]),
                rrb.Tabs(rho, decision, features, error, active_tab=0),
                row_shares=[3.0, 2.0],
            ),
            rrb.Vertical(
                events,
                rrb.Tabs(top, world, crops, legend, active_tab=0),
                row_shares=[1.0, 1.0],
            ),
            column_shares=[3.0, 1.3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINES[0],
                      play_state="following" if live else "paused"),
    )


def top_down_view(trackers: Sequence[str], *,
                  overrides: Mapping[Any, Any] | None = None) -> rrb.Spatial3DView:
    """The odom plane from straight above, following the robot (see the module docstring)."""
    contents = ["+ world/**", "- world/robot/camera", "- world/robot/camera/**",
                *[f"+ world/{t}/{leaf}/**" for t in trackers for leaf in ("gate", "tracks")]]
    return rrb.Spatial3DView(
        name="top-down (odom)",
        origin="world",
        contents=contents,
        overrides=dict(overrides or {}),
        eye_controls=rrb.EyeControls3D(
            position=(0.0, -0.01, TOP_HEIGHT_M),
            look_target=(0.0, 0.0, 0.0),
            eye_up=(0.0, 1.0, 0.0),
            tracking_entity="world/robot",
        ),
    )
