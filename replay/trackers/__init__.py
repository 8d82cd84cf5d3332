"""Pure tracker cores: ``alg1`` (the paper's LRF + camera fusion), ``mil`` (its baseline) and
``fusion`` (alg1's rho inside a motion gate, among tracked people; docs/fusion.md).

Importing this package registers them by name (``create("alg1")``). Nothing here imports Rerun
or touches files.
"""

from replay.trackers import alg1 as alg1
from replay.trackers import fusion as fusion
from replay.trackers import legs as legs
from replay.trackers import mil as mil
from replay.trackers.base import (
    Box,
    Event,
    Features,
    Gate,
    PersonTrack,
    Probing,
    Rejection,
    RhoTerms,
    State,
    Tracker,
    TrackStep,
    create,
    names,
    register,
)

__all__ = [
    "Box", "Event", "Features", "Gate", "PersonTrack", "Probing", "Rejection", "RhoTerms",
    "State", "TrackStep", "Tracker", "create", "names", "register",
]
