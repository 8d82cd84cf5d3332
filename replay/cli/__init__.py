"""The ``replay`` command line. Thin: parse, call the library, print (DESIGN 10).

Each command lives in its own module with a ``register(app)`` function.
"""

from __future__ import annotations

import importlib

import typer

from replay import __version__
from replay.cli.common import setup_logging
from replay.cli.help import TidyGroup

app = typer.Typer(
    name="replay",
    help="Replay robot person-following recordings through trackers; inspect, score, annotate.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=TidyGroup,
)

COMMAND_MODULES = ("info", "run", "score", "annotate", "sim", "batch", "protocol", "train_legs")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"replay {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log more to stderr."),
) -> None:
    setup_logging(verbose)


for _name in COMMAND_MODULES:
    try:
        _mod = importlib.import_module(f"replay.cli.{_name}")
    except ModuleNotFoundError as _err:  # a command module not written yet
        if _err.name != f"replay.cli.{_name}":
            raise
        continue
    _mod.register(app)


def _stop(signum: int, _frame: object) -> None:
    """SIGTERM stops a command as Ctrl-C does: its worker processes are terminated, what was
    finished is kept (a protocol or batch resumes from its cache)."""
    import sys

    print(f"replay: stopped by signal {signum}; finished work is kept, the same command "
          f"resumes it", file=sys.stderr)
    raise SystemExit(128 + signum)


def install_stop_handler() -> None:
    import signal

    signal.signal(signal.SIGTERM, _stop)


def main() -> None:
    install_stop_handler()
    app()
