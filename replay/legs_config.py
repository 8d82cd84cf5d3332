"""The ``[legs]`` config section: the laser-only leg tracker (``replay/trackers/legs.py``).

Defaults follow the published method (Leigh et al., ICRA 2015) where it gives a value; where it
does not, the default is this project's choice, marked "(ours)" and explained in the tracker's
module docstring.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from replay.config import InitConfig, LrfImageConfig, _check, register_config


@dataclass(frozen=True)
class LegsConfig:
    """The leg detector and tracker after Leigh et al. 2015."""

    #: LRF_img geometry, only to report pixels (``target_px``, candidates) like the other trackers.
    lrf: LrfImageConfig = field(default_factory=LrfImageConfig)
    #: Target selection: the nearest person track in this sector and range (alg1's init rule).
    init: InitConfig = field(default_factory=InitConfig)

    # --- clustering
    #: A point joins a cluster when it is closer than this to one of its points (published 0.13).
    cluster_join_m: float = 0.13
    #: How many following valid beams the neighbour search looks at (ours: 3, so one stray
    #: return between two points of a leg does not split it).
    cluster_window_beams: int = 3
    #: Clusters with fewer points are dropped (published 3).
    min_points: int = 3
    #: Clusters farther than this are not classified (published 10 m).
    max_detect_range_m: float = 10.0

    # --- classifier
    #: A forest exported by ``replay train-legs`` (.npz beside its .json manifest); "" uses the
    #: model shipped in the package.
    model: str = ""
    #: A cluster with P(leg) at least this may update an existing leg track (published 0.1,
    #: "confidence to maintain a track").
    match_min_p: float = 0.1
    #: A cluster with P(leg) at least this may start a new leg track (ours).
    new_track_min_p: float = 0.5

    # --- Kalman filter (constant velocity, per leg track)
    #: Process noise: white acceleration standard deviation, m/s^2 (ours; legs swing hard).
    accel_std_mps2: float = 3.0
    #: Measurement noise of a cluster centroid, metres (ours).
    meas_std_m: float = 0.05
    #: Initial velocity standard deviation of a new track, m/s (ours).
    init_vel_std_mps: float = 1.0

    # --- association (global nearest neighbour, linear_sum_assignment)
    #: Gate on the squared Mahalanobis distance of a cluster from a track's prediction
    #: (chi-square, 2 degrees of freedom, 99%).
    gate_chi2: float = 9.21
    #: And a hard gate in metres, so a coasting track's growing covariance cannot swallow the scan.
    gate_max_m: float = 0.45

    # --- track confidence and deletion
    #: Confidence update: c <- (1 - gain) c + gain p, p the matched P(leg), 0 when unmatched (ours).
    confidence_gain: float = 0.3
    #: A leg track whose confidence falls below this is deleted (published 0.1).
    min_confidence: float = 0.1
    #: A leg track whose position standard deviation exceeds this is deleted (published 0.9 m).
    max_std_m: float = 0.9

    # --- pairing legs into people
    #: Two leg tracks closer than this may form a person (published 0.8 m).
    max_pair_dist_m: float = 0.8
    #: They must move this far together (midpoint displacement) to form one (published 0.5 m).
    pair_travel_m: float = 0.5

    # --- local occupancy grid of non-person points
    #: Grid cell size, metres (published 0.05).
    grid_res_m: float = 0.05
    #: Grid side, metres; it is re-centred on the robot as it drives (ours).
    grid_side_m: float = 12.0
    #: Log-odds added to a cell hit by a non-person point (ours).
    grid_hit_logodds: float = 0.4
    #: Log-odds added to a cell a beam passed through (ours).
    grid_free_logodds: float = -0.4
    #: Log-odds clamp, so a moved object clears in finite time (ours).
    grid_clamp_logodds: float = 4.0
    #: A cell at or above this occupancy probability is static: no new leg track starts there
    #: and no person is formed there (ours; 0.95 is about 8 hits in a row).
    static_occupied_p: float = 0.95
    #: A step carries a copy of the grid (for the viewer) every this many scans; 0: never (ours).
    grid_snapshot_every: int = 5

    def __post_init__(self) -> None:
        _check(self.cluster_join_m > 0, "legs.cluster_join_m must be > 0")
        _check(self.cluster_window_beams >= 1, "legs.cluster_window_beams must be >= 1")
        _check(self.min_points >= 1, "legs.min_points must be >= 1")
        _check(self.max_detect_range_m > 0, "legs.max_detect_range_m must be > 0")
        _check(0 <= self.match_min_p <= 1, "legs.match_min_p must be in [0, 1]")
        _check(0 <= self.new_track_min_p <= 1, "legs.new_track_min_p must be in [0, 1]")
        _check(self.accel_std_mps2 > 0, "legs.accel_std_mps2 must be > 0")
        _check(self.meas_std_m > 0, "legs.meas_std_m must be > 0")
        _check(self.init_vel_std_mps > 0, "legs.init_vel_std_mps must be > 0")
        _check(self.gate_chi2 > 0, "legs.gate_chi2 must be > 0")
        _check(self.gate_max_m > 0, "legs.gate_max_m must be > 0")
        _check(0 < self.confidence_gain <= 1, "legs.confidence_gain must be in (0, 1]")
        _check(0 <= self.min_confidence < 1, "legs.min_confidence must be in [0, 1)")
        _check(self.max_std_m > 0, "legs.max_std_m must be > 0")
        _check(self.max_pair_dist_m > 0, "legs.max_pair_dist_m must be > 0")
        _check(self.pair_travel_m >= 0, "legs.pair_travel_m must be >= 0")
        _check(self.grid_res_m > 0, "legs.grid_res_m must be > 0")
        _check(self.grid_side_m > 2 * self.grid_res_m, "legs.grid_side_m must exceed 2 cells")
        _check(self.grid_hit_logodds > 0, "legs.grid_hit_logodds must be > 0")
        _check(self.grid_free_logodds < 0, "legs.grid_free_logodds must be < 0")
        _check(self.grid_clamp_logodds > 0, "legs.grid_clamp_logodds must be > 0")
        _check(0.5 < self.static_occupied_p < 1, "legs.static_occupied_p must be in (0.5, 1)")
        _check(self.grid_snapshot_every >= 0, "legs.grid_snapshot_every must be >= 0")


register_config("legs", LegsConfig)
