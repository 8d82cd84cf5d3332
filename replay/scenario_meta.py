"""What a simulated recording is: the ``/sim/scenario`` topic (one std_msgs/String of JSON).

The simulator writes it, at the first stamp, into recordings of scenarios that name a ``group``
(the hard suite's); the frame reader hands it on as ``RecordingMeta.scenario`` and the runner
stores it as ``summary.json`` ``recording.scenario``, where ``replay score --group-by`` finds the
``group``, ``speed_mps``, ``clothing`` and scenario ``name``. Since it lives inside the
recording, it survives copying and renaming the file or folder. Keys (schema
``replay.scenario/1``): ``schema``, ``name`` (the scenario without the run's seed suffix),
``recording`` (the name it was written as), ``group``, ``seed``, ``speed_mps`` (the scenario's
target speed before ``[vary]``), ``walk_speed_mps`` (after it), ``clothing``, ``start_gap_m``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from typing import Any

log = logging.getLogger("replay.scenario_meta")

SCENARIO_TOPIC = "/sim/scenario"
SCHEMA = "replay.scenario/1"


def encode_scenario_meta(meta: Mapping[str, Any]) -> str:
    """The message text: compact, key-sorted JSON (the same bytes for the same scenario)."""
    return json.dumps({"schema": SCHEMA, **meta}, sort_keys=True, separators=(",", ":"))


def decode_scenario_meta(text: str) -> dict[str, Any]:
    """The metadata of a message, or ``{}`` (with a warning) when it is not ours."""
    try:
        doc = json.loads(text)
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        log.warning("%s: not %s metadata; ignored", SCENARIO_TOPIC, SCHEMA)
        return {}
    return doc


def read_scenario_meta(source: Any) -> dict[str, Any]:
    """The first ``/sim/scenario`` message of an open ``replay.sources`` Source, or ``{}``."""
    conns = [c for c in source.readable() if c.name == SCENARIO_TOPIC.lstrip("/")]
    if not conns:
        return {}
    messages = source.messages(conns[:1])
    try:
        for conn, _, raw in messages:
            try:
                return decode_scenario_meta(str(source.deserialize(raw, conn).data))
            except Exception:  # an undecodable message: the recording is still usable
                log.warning("%s: undecodable; ignored", SCENARIO_TOPIC)
                return {}
    finally:
        close = getattr(messages, "close", None)
        if close is not None:
            close()
    return {}
