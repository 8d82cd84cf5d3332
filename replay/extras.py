"""Optional dependencies (extras): a missing one is one line naming the extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from replay.errors import ReplayError

#: Module -> (extra that installs it, what needs it).
EXTRAS = {
    "pybullet": ("sim", "the simulator"),
    "optuna": ("cluster", "--sweep"),
    "ray": ("cluster", "--ray"),
}


class MissingExtraError(ReplayError):
    """An optional dependency is not installed."""


def require(module: str) -> ModuleType:
    """Import ``module`` or raise MissingExtraError naming the extra that provides it."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name != module:
            raise
        extra, purpose = EXTRAS.get(module, ("all", module))
        raise MissingExtraError(f"{purpose} needs {module}, which is not installed: "
                                f"pip install 'replay[{extra}]'") from err
