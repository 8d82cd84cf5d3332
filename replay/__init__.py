"""replay: offline replay, visualisation and scoring of person-following trackers."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("replay")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+local"

__all__ = ["__version__"]
