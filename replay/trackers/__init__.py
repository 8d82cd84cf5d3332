"""Pure tracker cores: ``alg1`` (the paper's LRF + camera fusion) and ``mil`` (its baseline)."""

from replay.trackers.base import Box, Event, Features, State, Tracker, TrackStep, create, names, register

__all__ = ["Box", "Event", "Features", "State", "TrackStep", "Tracker", "create", "names", "register"]
