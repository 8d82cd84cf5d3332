"""What a local worker has imported before its unit starts (the fork server's preload).

A unit needs a process of its own (DESIGN 6: TrackerMIL's process-wide random state), and a
freshly spawned interpreter spends about 2 CPU s importing numpy, OpenCV, pandas, scipy and
replay before its first frame: over a 1000-unit protocol that is over half an hour of CPU. The
local executor therefore forks each unit from a server process that imported all of that once and
ran nothing else, so every unit still starts from the same untouched state.

Forking is only safe from a process with one thread, so the thread pools are pinned to one
thread before anything loads them, and pyarrow's jemalloc is told not to start its background
thread. Nothing here may run a tracker or draw a random number.
"""

from __future__ import annotations

import os

from replay.threads import pin_threads

pin_threads()
os.environ.setdefault("JE_ARROW_MALLOC_CONF", "background_thread:false")

import cv2  # noqa: E402
import numpy  # noqa: E402, F401
import pandas  # noqa: E402, F401
import pyarrow.parquet  # noqa: E402, F401

import replay.batch  # noqa: E402
import replay.frames  # noqa: E402
import replay.runner  # noqa: E402
import replay.scoring  # noqa: E402
import replay.trackers  # noqa: E402, F401

cv2.setNumThreads(1)


def thread_count() -> int:
    """Threads of this process (1 where forking from it is safe); 0 where it cannot be read."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 0
