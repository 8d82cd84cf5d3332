"""The user's own trackers: ``-t package.module:Class`` and the ``replay.trackers`` entry points.

A spec is resolved once in the parent (:func:`resolve_tracker`) and again, from the same spec,
inside the tracker's worker process (:func:`register_spec`), so a user's tracker runs in its own
fresh process exactly like the built-ins (DESIGN 6). The protocol is in docs/trackers.md.

* The tracker's name (table file, Rerun paths, config section) is the class's ``name``
  attribute when it is a plain identifier, else the class name in lower case; an entry point's
  name is the entry point's name.
* Its config section is built from the class's ``config_class`` attribute (a dataclass, like
  every built-in config); without one the tracker gets an empty config.
* A bad spec (no such module, no such class, not a tracker) is one ConfigError naming the spec.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import inspect
import re
from typing import Any

from replay.config import register_config
from replay.errors import ConfigError

GROUP = "replay.trackers"
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
#: Tracker name -> the spec ("module:Class") its worker resolves again.
_SPECS: dict[str, str] = {}


@dataclasses.dataclass(frozen=True)
class NoConfig:
    """The config of a user tracker that declares no ``config_class``."""


def _entry_points() -> dict[str, str]:
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=GROUP)}


def _load_class(spec: str) -> type:
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name.strip() or not attr.strip():
        raise ConfigError(f"tracker {spec!r}: expected a name or package.module:Class")
    try:
        module = importlib.import_module(module_name.strip())
    except ImportError as err:
        raise ConfigError(f"tracker {spec!r}: no module {module_name!r} ({err})") from err
    obj: Any = module
    for part in attr.strip().split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError(f"tracker {spec!r}: module {module_name!r} has no {attr!r}")
    if not inspect.isclass(obj):
        raise ConfigError(f"tracker {spec!r}: {attr!r} is not a class")
    missing = [m for m in ("reset", "step") if not callable(getattr(obj, m, None))]
    if missing:
        raise ConfigError(f"tracker {spec!r}: not a tracker (no {' or '.join(missing)} method)")
    config_class = getattr(obj, "config_class", None)
    if config_class is not None and not (inspect.isclass(config_class)
                                         and dataclasses.is_dataclass(config_class)):
        raise ConfigError(f"tracker {spec!r}: config_class must be a dataclass")
    return obj


def _name_of(cls: type) -> str:
    name = getattr(cls, "name", None)
    if isinstance(name, str) and _IDENT.match(name):
        return name
    return cls.__name__.lower()


def register_spec(spec: str, name: str) -> None:
    """Register the tracker class of ``spec`` under ``name`` (and its config class)."""
    from replay.trackers import register

    cls = _load_class(spec)
    register(name)(cls)
    register_config(name, getattr(cls, "config_class", None) or NoConfig)
    _SPECS[name] = spec


def resolve_tracker(spec: str) -> str:
    """A ``-t`` value -> the tracker's name, registering a user tracker on the way.

    Built-in names are returned as they are; ``module:Class`` is imported; any other name is
    looked up among the ``replay.trackers`` entry points.
    """
    import replay.trackers as trackers

    if spec in trackers.names():
        return spec
    if ":" in spec:
        cls = _load_class(spec)
        name = _name_of(cls)
        known = _SPECS.get(name)
        if (name in trackers.names() and known is None) or (known and known != spec):
            raise ConfigError(f"tracker {spec!r}: its name {name!r} is taken by another "
                              "tracker; give the class another name attribute")
        register_spec(spec, name)
        return name
    eps = _entry_points()
    if spec in eps:
        register_spec(eps[spec], spec)
        return spec
    known_names = sorted({*trackers.names(), *eps})
    raise ConfigError(f"unknown tracker {spec!r} (known: {', '.join(known_names)}; or give "
                      "package.module:Class)")


def resolve_trackers(specs: list[str]) -> list[str]:
    """:func:`resolve_tracker` for each ``-t`` value, in order."""
    return [resolve_tracker(s) for s in specs]


def spec_of(name: str) -> str | None:
    """The spec a user tracker was registered from (what its worker imports), or None."""
    return _SPECS.get(name)

