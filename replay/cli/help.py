"""Help text as a user reads it: no ``<bool>`` after flags, no ``<list[str]>``, no ``{path}``.

Typer labels every option with its Python type. Flags need none, repeatable options read better
with the value's shape (``ROLE=TOPIC``), and arguments are written in capitals in the usage line.
The group below swaps in subclasses that only change how help is shown.
"""

from __future__ import annotations

from typer import _click as click
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

#: Metavars of repeatable options, by parameter name.
LIST_METAVARS = {
    "tracker": "NAME",
    "topic": "ROLE=TOPIC",
    "overrides": "SECTION.FIELD=VALUE",
    "set_": "SECTION.FIELD=VALUE",
    "paths": "PATH",
}


class _Argument(TyperArgument):
    def display_type_rich(self, ctx: click.Context) -> str | None:
        return None if self.nargs != 1 else super().display_type_rich(ctx)

    def _usage_display_name(self) -> str:
        name = (self.metavar or self.name or "").upper()
        if self.nargs != 1:
            name += "..."
        return name if self.required else f"[{name}]"


class _Option(TyperOption):
    def display_type_rich(self, ctx: click.Context) -> str | None:
        if self.is_flag or self.is_bool_flag:
            return None
        if self.multiple and self.metavar:
            return f"{self.metavar}"
        return super().display_type_rich(ctx)


def _tidy(param: click.Parameter) -> None:
    if type(param) is TyperOption:
        if param.multiple and param.metavar is None:
            param.metavar = LIST_METAVARS.get(param.name or "", (param.name or "").upper())
        param.__class__ = _Option
    elif type(param) is TyperArgument:
        if param.nargs != 1 and param.metavar is None:
            param.metavar = LIST_METAVARS.get(param.name or "", (param.name or "").upper())
        param.__class__ = _Argument


class _Command(TyperCommand):
    def get_params(self, ctx: click.Context) -> list[click.Parameter]:
        params = super().get_params(ctx)
        for param in params:
            _tidy(param)
        return params


class TidyGroup(TyperGroup):
    """The root group: it, and every command and sub-group it hands out, show tidy help."""

    def get_params(self, ctx: click.Context) -> list[click.Parameter]:
        params = super().get_params(ctx)
        for param in params:
            _tidy(param)
        return params

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        cmd = super().get_command(ctx, cmd_name)
        if type(cmd) is TyperGroup:
            cmd.__class__ = TidyGroup
        elif type(cmd) is TyperCommand:
            cmd.__class__ = _Command
        return cmd
