"""``python -m replay.cli``: the same as the ``replay`` command."""

from replay.cli import main

main()
