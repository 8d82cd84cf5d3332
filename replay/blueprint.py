"""The default Rerun blueprint, built in one place (DESIGN 9).

The layout follows the paper's Fig. 2b: LRF_img beside the camera image, rho below them, and the
event log at the side. Features, error, the odom top view and the crops are tabs beside those.
Entity paths come from ``replay.rerun_log``; this module only arranges views over them.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb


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
            for leaf in ("rho", "theta", "sigma_tau", "false_positive")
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
    paths = ["world/path/robot", "world/path/truth", *[f"world/path/{t}" for t in ts]]
    world = rrb.Spatial3DView(
        name="world (odom)",
        origin="world",
        overrides={
            p: rrb.VisibleTimeRanges([_always("ros_time"), _always("frame")]) for p in paths
        },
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
                rrb.Tabs(rho, features, error, active_tab=0),
                row_shares=[3.0, 2.0],
            ),
            rrb.Vertical(
                events,
                rrb.Tabs(world, crops, legend, active_tab=0),
                row_shares=[1.0, 1.0],
            ),
            column_shares=[3.0, 1.3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="ros_time",
                      play_state="following" if live else "paused"),
    )
