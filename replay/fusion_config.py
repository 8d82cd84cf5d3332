"""The ``[fusion]`` config section: the robust fusion tracker (DESIGN 15; issue 10).

The laser and camera terms are alg1's (DESIGN 5.1, 5.2) with their own values here; the rest
is fusion's own: the target's motion model and gate, the other people's tracks, occlusion and
re-acquisition, and the camera's share of the decision. theta, lambda_6, lambda_7, camera_veto,
gate_p, reacquire_theta, reacquire_corr, max_coast_s and leg_merge_m are the best trial of
``benchmarks/fusion_sweep/`` (its ``space.toml`` and ``sweep.json`` are the provenance: a search
on hard-suite recordings of seed 2, never used while fusion was built, with a holdout), rounded
to 4 significant digits; the other fields keep the physical values given in their comments.

The leg-classifier, leg-pairing, hold and spawn fields (``use_leg_classifier``, ``p_leg_min``,
``leg_lateral_m``, ``still_speed_mps``, ``hold_radius_m``, ``pair_by_tracks``,
``radial_lateral_m`` and their neighbours) were added by hand, not swept: their values are
physical (leg spread, walking speed), and they were checked on
seed 0 of the hard suite (16 s) only, then measured once on the seed-1 holdout
(``benchmarks/fusion_sweep/hard_suite.md`` has the figures and the commands). So were
``person_max_width_m`` (0.6 -> 0.75) and ``person_top_m`` (1.1 -> 0.9), checked on seed 0 of
the hard suite and on 8 full-length paper-suite recordings (runs 0 and 1 of each speed and
clothing), then measured on the seed-1 holdout and on runs of the paper suite not looked at.
The turning rules (``stride_min_m``, ``stride_memory_s``, ``stride_lateral_m``,
``single_leg_std_m``, and the camera veto only beside another person) were set the same way:
physical values, checked on seed 0 of the hard suite and those 8 paper recordings, then
measured on the seed-1 holdout and on protocol seeds not looked at (docs/fusion.md).
``isolation_walked_m``, ``stood_s``, ``reacquire_own_leg`` and ``own_leg_radius_m`` (who
counts as someone near the target, and ending an occlusion on its own leg when no one is) were
set from the failures of seed 0 (a turn through the lab door, sitting down) and of two
closed-loop runs with physical values, then measured on seeds 1 and 3
(``benchmarks/fusion_sweep/hard_suite.md``). ``confirm_hits`` (M-of-N confirmation: a
track measured once is dropped at its first miss) was set from a false positive of seed 1 and
measured on seeds 0, 1 and 3. ``track_catch_up`` (a track that missed takes a free leg near its
prediction before a new track starts there) was set from seed 1's passers-by and measured on
seeds 0, 3 and 4. ``still_stride_cut``, and ``cross_leg_mps`` and ``cross_leg_ratio`` (a
foot moving across the target's way is a crosser's), were set from look-alike
crossings of seeds 0, 4, 5, 6 and 7 with physical values (a swinging foot's speed; a heading
30 deg off), then measured on seeds 0-8 (8 never looked at) and the open-loop protocol;
``cross_own_leg`` (but not the target's own turning foot) from the four open-loop runs the
crossing rule broke at the paper route's corners, then measured on hard-suite seeds 0-8, seed 9
(new) and the whole open-loop protocol.
``spawn_step_m`` and ``stood_leash_m`` (a turn's first step is the target's; a track that never
walked takes none of its legs) were set from the 22 m corner of open-loop protocol runs (seeds
28, 30 and 49) with physical values (a stride; a door frame's return), then measured on the hard
suite's seeds 0, 1 and 3 and the whole protocol. ``reacquire_on_fixed`` and
``reacquire_static_scans`` (no occlusion ends where something that is no leg stood) were set
from the open-loop false positives left after those (0.9 m/s seeds 2 and 9: a wall end in view
for 4 scans before the one that called it a leg; 0.5 m/s seed 41), then measured the same way.
``reacquire_other_leg`` (nor on another person's other leg, when false) comes from synthetic
look-alikes beside a hidden target (tests/test_fusion_legs.py); measured on the hard suite's
seeds 0, 1 and 3 and 51 protocol runs, it is left allowed
(``benchmarks/fusion_sweep/hard_suite.md``). """

from __future__ import annotations

from dataclasses import dataclass, field

from replay.config import (
    Alg1Config,
    InitConfig,
    LrfImageConfig,
    MilParams,
    N0Columns,
    _check,
    register_config,
)


@dataclass(frozen=True)
class FusionConfig:
    """fusion: alg1's rho inside a constant-velocity gate, among tracked people."""

    #: LRF_img geometry (DESIGN 4), as alg1's.
    lrf: LrfImageConfig = field(default_factory=LrfImageConfig)
    #: Initialisation on the nearest object (DESIGN 5.4) and the scan clustering.
    init: InitConfig = field(default_factory=InitConfig)
    #: (s) With no person-sized detection in alg1's initial sector and range, wait this long
    #: from the first frame before starting on alg1's nearest object: the first scans may
    #: miss the person, and the nearest object is then a wall.
    init_wait_s: float = 1.0
    #: The camera TrackerMIL's parameters (DESIGN 6).
    mil: MilParams = field(default_factory=MilParams)

    # --- rho: alg1's terms (DESIGN 5.1, 5.2)
    #: Candidates laid out around the predicted target (sunflower pattern).
    K: int = 60
    #: Radius of that pattern in LRF_img pixels (1 px = 1 cm at the default geometry).
    candidate_radius_px: float = 40.0
    #: Candidates laid out around each person-like cluster inside the gate (radius d/4).
    K_cluster: int = 20
    #: A candidate is accepted when its rho is under theta.
    theta: float = 53.89
    #: Under sigma_tau the match is confident: the camera tracker may restart, S may refresh.
    sigma_tau: float = 7.0
    #: n5 (wall) needs |pearson(x, f)| >= sigma_1.
    sigma_1: float = 0.9
    #: n7 = 1 when corr(S, C_p) < sigma_2.
    sigma_2: float = 0.8
    #: Weight of n0 (max contour distance).
    lambda_0: float = 1.0
    #: Weight of n1 (local minima).
    lambda_1: float = 1.0
    #: Weight of n2 (discontinuities).
    lambda_2: float = 1.0
    #: Weight of n3 (support size).
    lambda_3: float = 1.0
    #: Weight of n4 (depth span).
    lambda_4: float = 1.0
    #: Weight of n5 (wall).
    lambda_5: float = 1.0
    #: Weight of n6 (camera tracker agreement); large so the camera takes part (DESIGN 5.2).
    lambda_6: float = 11.58
    #: Weight of n7 (appearance mismatch): with n7 = 1 only a laser match under theta - lambda_7
    #: (about 23.5) survives, so the camera vetoes all but good laser matches.
    lambda_7: float = 30.37
    #: n2 counts jumps of f above this many pixels.
    jump_px: int = 2
    #: n5 needs at least this many support columns.
    line_min_px: int = 10
    #: n0 over the columns non-empty in both patches (the variant that works, DESIGN 5.2).
    n0_columns: N0Columns = N0Columns.COMMON
    #: H-S histograms count every hist_stride_px-th pixel (1 = all), as alg1.
    hist_stride_px: int = 3

    # --- the camera
    #: Width of the person's rectangle for C_p (m).
    person_width_m: float = 0.5
    #: Bottom of the rectangle above the floor (m): the thighs, which a low camera sees best.
    person_bottom_m: float = 0.3
    #: Top of the rectangle (m): the thighs. A webcam at 0.4 m sees up to 0.9 m on a person
    #: about 1 m away (1.1 m, the hips, leaves the image within 1.15 m), so C_p of a near
    #: person is whole, and the camera can refuse a crosser near the robot.
    person_top_m: float = 0.9
    #: C_p is at most this share of the image's width and of its height, so a near person
    #: never makes it the whole image.
    cp_max_share: float = 0.6
    #: When TrackerMIL refuses C_p at init, shrink it by this factor around its centre ...
    init_shrink: float = 0.7
    #: ... at most this many times.
    init_shrink_tries: int = 4
    #: S is refreshed as S <- (1 - rate) S + rate hist(C_p) while isolated and confident.
    s_refresh_rate: float = 0.1
    #: Isolated: no other person track nearer the target than this (m).
    isolation_m: float = 1.0
    #: ... not counting a track that has stood: older than ``stood_s`` and never measured
    #: this far from where it started (m). A door frame, a chair leg or a wall end that the
    #: leg classifier takes for a leg stays put. 0 counts every track.
    isolation_walked_m: float = 0.5
    #: (s) A newer track counts whatever it walked: a person may start beside the target, or
    #: be measured by one planted leg for a few scans.
    stood_s: float = 1.0
    #: ... and so has a track started where something that is no leg stood: in the last
    #: ``static_memory_s`` (s) a cluster within ``static_radius_m`` (m) in at least
    #: ``static_scans`` scans, the leg classifier calling it no leg in at least
    #: ``static_share`` of them. A door frame or a chair leg stands there all along and
    #: looks like a leg now and then (its centroid moves with the view); a walking person's
    #: foot stands for half a stride and is a leg throughout.
    static_memory_s: float = 2.0
    static_share: float = 0.5
    static_radius_m: float = 0.25
    static_scans: int = 5
    #: A track started where something stood (above) and that has not walked
    #: ``isolation_walked_m`` takes no detection within ``leg_merge_m`` of the target's
    #: prediction farther than this (m) from where it started: a door frame's track, its gate
    #: grown from an unknown velocity, took the target's other leg as the person turned past
    #: it (0: no such rule).
    stood_leash_m: float = 0.3
    #: Whether an occlusion or a loss may end on a detection where something that is no leg
    #: stood (the ``static_*`` test above). False: never. Coasting, the gate grows over the
    #: wall ends and door posts the classifier takes for a leg in one scan, and the person's
    #: own legs never stand there that long calling themselves no leg.
    reacquire_on_fixed: bool = False
    #: ... asking ``static_scans`` of this many scans only: a wall end comes into view a few
    #: scans before the view that makes it a leg.
    reacquire_static_scans: int = 3
    #: Whether an occlusion or a loss may end on another person's other leg: a detection
    #: nearer a track measured this scan (born while the target was seen, farther than
    #: ``leg_merge_m`` from it, and not stood) than the target's prediction, within
    #: ``leg_merge_m`` of it. A person's legs 0.3 m apart are often two detections; the track
    #: takes one, and the target's grown gate, with a look-alike 0.8-1.2 m beside a hidden
    #: target, took the other. False refuses it, but on the paper route a track born on the
    #: target's own leg at a corner then keeps the target from its other leg (a run lost at
    #: 22 m of 38 and a false positive): allowed by default, for crowds beside the person.
    reacquire_other_leg: bool = True
    #: While occluded with no one near, the target's own leg detection (the association's,
    #: inside the gate) is taken back without asking rho or the camera, as while tracking.
    reacquire_own_leg: bool = True
    #: ... only within this distance of the prediction (m): the gate grows while coasting, and
    #: a leg-like return a metre or two away, once the robot has stopped, is not the target's
    #: leg coming back. 0.7 is ``leg_merge_m``, the farthest one leg can be from its person.
    own_leg_radius_m: float = 0.7
    #: A candidate whose rho is otherwise not asked (on the target's own leg detection; on a
    #: held still target's while another track is near) is refused when its camera terms
    #: (lambda_6 n6 + lambda_7 n7) reach this: with lambda_7 = 30.37, when n7 = 1 (its C_p
    #: does not look like S, e.g. another person crossing there); n6 alone (at most lambda_6)
    #: never does.
    camera_veto: float = 26.61

    # --- the target's motion model (constant velocity, odom frame)
    #: Chi-square probability of the 2-dof motion gate (0.9848: chi2 = 8.37); nothing outside
    #: it is accepted.
    gate_p: float = 0.9848
    #: Process noise: white acceleration, standard deviation (m/s^2).
    accel_std_mps2: float = 1.0
    #: Measurement noise of a laser position (m).
    meas_std_m: float = 0.12
    #: Initial velocity uncertainty (m/s).
    init_vel_std_mps: float = 0.8
    #: The position uncertainty stops growing at this standard deviation (m) while unseen.
    max_pos_std_m: float = 1.5
    #: Speeds above this (m/s) are clipped: people do not run in a corridor.
    max_speed_mps: float = 2.0

    # --- occlusion and re-acquisition
    #: Coast on the prediction (state occluded) for up to this long (s), then lost.
    max_coast_s: float = 1.528
    #: Re-acquisition needs the laser part of rho under this ...
    reacquire_theta: float = 30.21
    #: ... and, when the candidate's C_p is in view, corr(S, C_p) at least this.
    reacquire_corr: float = 0.7705

    # --- the other people
    #: A cluster is person-like when it spans at most this (m; the diagonal of its bounding
    #: box: a long skirt seen from the side while turning spans 0.65 m) ...
    person_max_width_m: float = 0.75
    #: ... and person-like clusters nearer than this (m) are one person (two legs).
    leg_merge_m: float = 0.7044
    #: While the target walks at least this fast (m/s) ...
    walking_speed_mps: float = 0.3
    #: ... two clusters more than this (m) apart across its heading are not both its legs.
    leg_lateral_m: float = 0.35
    #: The target's last stride (its legs at least ``stride_min_m`` apart in the pair that
    #: measured it) is a second heading for that rule for ``stride_memory_s`` (s), with
    #: ``stride_lateral_m`` (m, about a hip's width: it is the legs' own line, not a noisy
    #: velocity) in place of ``leg_lateral_m``: at a corner the body, and the line its legs
    #: part along, turns before the walking direction does.
    stride_min_m: float = 0.3
    stride_memory_s: float = 1.0
    stride_lateral_m: float = 0.2
    #: A single leg measures the person's centre with this much more noise (m, about half a
    #: stride's offset): a one-leg measurement moves the target's filter less, and while no
    #: one else is within ``isolation_m`` a pair about the prediction is preferred to one of
    #: its legs (beside someone a pair may be one leg of each, so the nearest option wins).
    single_leg_std_m: float = 0.2
    #: Every other person track pairs its own legs by its prediction and heading, as the target
    #: does, before the clusters left are paired nearest first ...
    pair_by_tracks: bool = True
    #: ... where no heading is known (the start, a person not tracked yet), two clusters
    #: farther apart than this (m) across their bearing from the laser are not one person's
    #: legs: people side by side, walking away from or towards the robot, are not paired leg
    #: with leg across them (inf: no such rule). The value is ``leg_lateral_m``'s.
    radial_lateral_m: float = 0.35
    #: Chi-square probability of the gate that associates a cluster with a person track.
    track_gate_p: float = 0.99
    #: A person track unseen for this long (s) is dropped.
    track_max_coast_s: float = 1.0
    #: A candidate nearer than this (m) to a cluster owned by another track is that person's.
    own_radius_m: float = 0.3
    #: No person track starts on a cluster where the target's other leg may be: while it walks,
    #: within this (m) along its heading and ``leg_lateral_m`` across it (the simulated
    #: person's legs are up to about 0.7 m apart in mid-stride) ...
    spawn_clear_m: float = 0.9
    #: ... and while it is slower than ``walking_speed_mps``, within this (m) of it (its
    #: estimate may lag its legs when it slows down).
    spawn_still_m: float = 0.7
    #: ... cut, while it walked and its legs last parted within ``stride_memory_s``, to
    #: ``leg_lateral_m`` across that stride: a walking target measured on its planted leg
    #: slows in its filter under ``walking_speed_mps`` while its legs still part along its
    #: way, and a passer-by's foot 0.6 m beside it started no track and was taken for its leg
    #: (false: the whole disc). Not at the start, before it walked: there a person beside it
    #: is paired as one before its feet start tracks of their own.
    still_stride_cut: bool = True
    #: ... and when one leg measured the target, within this (m) of that leg whatever the
    #: heading: at a corner the first step of the turn lands across the old heading, up to a
    #: stride from the planted leg, before the filter's velocity or the stride line has
    #: turned (0: no such rule). A person beside the target was tracked before it got there.
    spawn_step_m: float = 0.7
    #: A person track that missed this scan (measured at least ``confirm_hits`` times, not
    #: one that has stood) takes a free leg within ``spawn_step_m`` of its prediction rather
    #: than a new track starting there: at the laser's range edge one leg at a time is seen,
    #: and a filter fed by the planted leg predicts the person standing while the next step
    #: lands a stride ahead; a new track there took the person's identity over when the old
    #: one ran out of coast (false: a new track starts).
    track_catch_up: bool = True
    #: A person track nearer than this (m) to the measured target ...
    absorb_m: float = 0.3
    #: ... and moving with it (relative speed under this, m/s) was on its legs: dropped.
    absorb_rel_mps: float = 0.6
    #: A track measured fewer times than this is tentative: it is dropped at its first miss
    #: rather than coasting with a gate grown from its unknown velocity, which let it jump
    #: onto the next leg that passed (often the target's). 0 or 1: every track coasts.
    confirm_hits: int = 2
    #: While someone is near the target (not isolated), a detection that moved across the
    #: target's way (its heading; standing, its recent stride) faster than this (m/s) since
    #: the nearest detection of the scan before (within ``leg_merge_m`` / 2) is not the
    #: target's: a crosser's swinging foot moves 2-3 m/s across it, the target's own feet
    #: along it (inf: no such rule).
    cross_leg_mps: float = 1.5
    #: ... and at least this many times more across it than along it (a filter's heading
    #: 30 deg off makes a step along the way as much across it as along).
    cross_leg_ratio: float = 2.0
    #: ... and only while the target was measured at the scan before, and not from a
    #: detection that may have been its foot then (it measured the target or was associated
    #: with it, or a track born on its legs had it): that is its own leg swinging, and a
    #: turn's step moves across the heading the filter still has (false: any detection; on
    #: the paper route that refused the target's own turning foot at the 32 m corner, where
    #: a track on its other leg counts as someone near: open loop, one false positive and
    #: three runs lost in 200).
    cross_own_leg: bool = True

    # --- the leg classifier (the ``legs`` tracker's random forest, the shipped model)
    #: Use it: when the target's first detection is a leg, only leg clusters measure the target,
    #: start person tracks or are followed while walking (walls, chairs, table legs are not
    #: legs); a target in a skirt or coat (no leg at init) keeps every person-sized cluster.
    use_leg_classifier: bool = True
    #: A cluster whose P(leg) is at least this is a leg.
    p_leg_min: float = 0.5
    #: Clusters: a return joins a cluster closer than this (m) to one of its points among the
    #: next ``cluster_window_beams`` returns (the leg detector's clustering, which the
    #: classifier was trained on).
    cluster_join_m: float = 0.13
    #: See ``cluster_join_m``.
    cluster_window_beams: int = 3

    # --- a target standing still or sitting (its legs merge, or stop looking like legs)
    #: Under this speed (m/s) the target is still ...
    still_speed_mps: float = 0.25
    #: ... and any person-sized cluster this near (m) its prediction, no other person's, measures
    #: it whatever its rho, so it is held rather than lost.
    hold_radius_m: float = 0.5

    def __post_init__(self) -> None:
        _check(self.K >= 1 and self.K_cluster >= 0, "K must be >= 1 and K_cluster >= 0")
        _check(self.candidate_radius_px > 0, "candidate_radius_px must be > 0")
        _check(self.theta > 0 and self.sigma_tau >= 0, "theta must be > 0, sigma_tau >= 0")
        _check(-1 <= self.sigma_2 <= 1 and 0 <= self.sigma_1 <= 1, "sigma_1, sigma_2 out of range")
        _check(all(v >= 0 for v in self.lambdas), "lambda_i must be >= 0")
        _check(self.jump_px >= 0 and self.line_min_px >= 2, "jump_px >= 0, line_min_px >= 2")
        _check(self.hist_stride_px >= 1, "hist_stride_px must be >= 1")
        _check(self.person_width_m > 0, "person_width_m must be > 0")
        _check(0 <= self.person_bottom_m < self.person_top_m, "need 0 <= person_bottom_m < top")
        _check(0 < self.cp_max_share <= 1, "cp_max_share must be in (0, 1]")
        _check(0 < self.init_shrink < 1 and self.init_shrink_tries >= 0, "bad init_shrink")
        _check(self.init_wait_s >= 0, "init_wait_s must be >= 0")
        _check(0 <= self.s_refresh_rate <= 1, "s_refresh_rate must be in [0, 1]")
        _check(self.isolation_m >= 0, "isolation_m must be >= 0")
        _check(self.own_leg_radius_m >= 0, "own_leg_radius_m must be >= 0")
        _check(min(self.static_memory_s, self.static_radius_m, self.static_scans,
                   self.reacquire_static_scans) >= 0 and
               0 <= self.static_share <= 1,
               "bad static_memory_s/static_share/static_radius_m/static_scans/"
               "reacquire_static_scans")
        _check(self.isolation_walked_m >= 0 and self.stood_s >= 0 and self.stood_leash_m >= 0,
               "isolation_walked_m, stood_s and stood_leash_m must be >= 0")
        _check(self.camera_veto >= 0, "camera_veto must be >= 0")
        _check(0 < self.gate_p < 1 and 0 < self.track_gate_p < 1, "gate_p must be in (0, 1)")
        _check(self.accel_std_mps2 > 0 and self.meas_std_m > 0, "noise must be > 0")
        _check(self.init_vel_std_mps >= 0 and self.max_pos_std_m > 0, "bad uncertainty")
        _check(self.max_speed_mps > 0, "max_speed_mps must be > 0")
        _check(self.max_coast_s >= 0 and self.track_max_coast_s >= 0, "coast times must be >= 0")
        _check(self.reacquire_theta > 0 and -1 <= self.reacquire_corr <= 1, "bad reacquire")
        _check(self.person_max_width_m > 0 and self.leg_merge_m >= 0, "bad person size")
        _check(self.own_radius_m >= 0, "own_radius_m must be >= 0")
        _check(min(self.stride_min_m, self.stride_memory_s, self.stride_lateral_m,
                   self.single_leg_std_m) >= 0,
               "stride_min_m, stride_memory_s, stride_lateral_m, single_leg_std_m must be >= 0")
        _check(self.walking_speed_mps >= 0 and self.leg_lateral_m > 0 and self.radial_lateral_m > 0,
               "bad walking/lateral")
        _check(self.confirm_hits >= 0, "confirm_hits must be >= 0")
        _check(self.cross_leg_mps > 0 and self.cross_leg_ratio >= 0,
               "cross_leg_mps must be > 0 (inf: no such rule), cross_leg_ratio >= 0")
        _check(min(self.spawn_clear_m, self.spawn_still_m, self.spawn_step_m, self.absorb_m,
                   self.absorb_rel_mps) >= 0, "bad spawn_clear_m/spawn_still_m/absorb_m")
        _check(0 <= self.p_leg_min <= 1, "p_leg_min must be in [0, 1]")
        _check(self.cluster_join_m > 0 and self.cluster_window_beams >= 1, "bad clustering")
        _check(self.still_speed_mps >= 0 and self.hold_radius_m >= 0, "bad still/hold values")

    @property
    def lambdas(self) -> tuple[float, ...]:
        return tuple(getattr(self, f"lambda_{i}") for i in range(8))

    def rho_config(self) -> Alg1Config:
        """The same rho terms as an Alg1Config, for alg1's pure feature and rho functions."""
        return Alg1Config(
            lrf=self.lrf, init=self.init, mil=self.mil, K=self.K,
            epsilon_px=self.candidate_radius_px,
            theta=self.theta, sigma_tau=self.sigma_tau, sigma_1=self.sigma_1,
            sigma_2=self.sigma_2, lambda_0=self.lambda_0, lambda_1=self.lambda_1,
            lambda_2=self.lambda_2, lambda_3=self.lambda_3, lambda_4=self.lambda_4,
            lambda_5=self.lambda_5, lambda_6=self.lambda_6, lambda_7=self.lambda_7,
            jump_px=self.jump_px, line_min_px=self.line_min_px, n0_columns=self.n0_columns,
            person_width_m=self.person_width_m, person_height_m=self.person_top_m,
            hist_stride_px=self.hist_stride_px,
        )


register_config("fusion", FusionConfig)
