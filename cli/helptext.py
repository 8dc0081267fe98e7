"""How ``--help`` reads and how a usage error is said: one wrap at the terminal's width, one metavar style, one line.

Docstrings in the source are wrapped by hand; the help shows each prose paragraph as one paragraph that Rich
wraps once, at the terminal's width (:func:`paragraphs`; Typer's rich mode keeps a docstring's single line
breaks, so a hand-wrapped docstring would be wrapped twice). An indented line (an example command) stays a line.

Metavars say the type in one style, Click's: ``TEXT``, ``INTEGER``, ``FLOAT``, ``PATH``, a choice as
``[a|b|c]``, nothing for a flag; arguments are upper-case names in the usage line (``NUMBER``, ``RUN...``,
``[NAME]``), never ``{name}``. Typer builds its own parameter objects; :func:`tidy` gives them our display.

A usage error (a typo of a command or an option, a bad choice, a missing argument) is one line on stderr,
``error: ...`` with the closest names (difflib), exit 2 (:func:`usage_error_line`).
"""

from __future__ import annotations

import difflib
import inspect
import re
from typing import Any, get_args, get_origin

import typer
from typer.core import TyperArgument, TyperOption


def paragraphs(text: str | None) -> str | None:
    """``text`` with each prose paragraph on one line: lines joined with a space, paragraphs (blank-line
    separated) kept; an indented line (an example) is kept as a line of its own. None stays None."""
    if not text:
        return text
    out = []
    for para in re.split(r"\n[ \t]*\n", inspect.cleandoc(text)):
        merged: list[str] = []
        for line in para.split("\n"):
            if merged and line.strip() and not line[:1].isspace() and not merged[-1][:1].isspace():
                merged[-1] = f"{merged[-1].rstrip()} {line.strip()}"
            elif line.strip():
                merged.append(line.rstrip())
        out.append("\n".join(merged))
    return "\n\n".join(p for p in out if p)


def type_word(param: Any) -> str:
    """The metavar of ``param``: ``TEXT``, ``INTEGER``, ``FLOAT``, ``PATH``, ``[a|b|c]``; ``""`` for a flag."""
    if isinstance(param, TyperOption) and param.is_flag:
        return ""
    d = param.type_descriptor
    if d.is_choice:
        return "[" + "|".join(str(c) for c in d.choices) + "]"
    if d.is_path:
        return "PATH"
    ann = d.annotation
    if get_origin(ann) is list:  # a repeatable option (or a variadic argument): one value each time
        (ann,) = get_args(ann)
    name = getattr(ann, "__name__", str(ann))
    return {"str": "TEXT", "int": "INTEGER", "float": "FLOAT"}.get(name, name.upper())


class _Option(TyperOption):
    """A Typer option whose help shows :func:`type_word`."""

    def display_type_rich(self, ctx) -> str | None:
        return self.metavar if self.metavar is not None else type_word(self)


class _Argument(TyperArgument):
    """A Typer argument shown as ``NAME`` (``NAME...`` repeated, ``[NAME]`` optional), its type by :func:`type_word`."""

    @property
    def display_name_raw(self) -> str:
        return self.metavar if self.metavar is not None else self.name.upper()

    def display_type_rich(self, ctx) -> str | None:
        return type_word(self)

    def _usage_display_name(self) -> str:
        name = self.display_name_raw + ("..." if self.nargs != 1 else "")
        return name if self.required else f"[{name}]"


def tidy(command: Any, help_names: tuple[str, ...] = ("-h", "--help")) -> None:
    """Give ``command`` and every command below it paragraph help and our metavars (idempotent).

    ``help_names``: the help option's names (the app's ``help_option_names``); Click makes that option on first
    use and keeps it, so it is made here, to be shown in our style too."""
    from types import SimpleNamespace

    command.help = paragraphs(command.help)
    if getattr(command, "short_help", None):
        command.short_help = paragraphs(command.short_help)
    help_option = command.get_help_option(SimpleNamespace(help_option_names=list(help_names)))
    for p in [*command.params, *([help_option] if help_option is not None else [])]:
        if getattr(p, "help", None):
            p.help = paragraphs(p.help)
        if type(p) is TyperOption:
            p.__class__ = _Option  # Typer made it; only its display changes
        elif type(p) is TyperArgument:
            p.__class__ = _Argument
    for sub in getattr(command, "commands", {}).values():
        tidy(sub, help_names)


def _closest(word: str, names) -> list[str]:
    return difflib.get_close_matches(word, sorted(set(names)), n=3, cutoff=0.6)


def _did_you_mean(matches: list[str]) -> str:
    if not matches:
        return ""
    return "; did you mean " + " or ".join(repr(m) for m in matches) + "?"


def usage_error_line(exc: Any) -> str:
    """One line for a Click usage error (without the ``error: `` prefix): what was wrong, and the closest names
    or where the help is."""
    from typer._click.exceptions import BadParameter, MissingParameter, NoSuchOption

    ctx = getattr(exc, "ctx", None)
    where = ctx.command_path if ctx is not None else "sgim-repro"
    see = f"(`{where} --help` lists them)"
    message = " ".join(str(exc.message).split())
    if isinstance(exc, NoSuchOption):
        names = [o for p in ctx.command.params for o in (*p.opts, *p.secondary_opts)] if ctx is not None else []
        names += list(ctx.help_option_names) if ctx is not None else []
        matches = _closest(exc.option_name, [n for n in names if n.startswith("--")] or names)
        return f"no option {exc.option_name!r} for `{where}`" + (_did_you_mean(matches) or f" {see}")
    m = re.fullmatch(r"No such command '(.*)'\.(?: Did you mean .*)?", message)
    if m is not None and ctx is not None:
        name = m.group(1)
        matches = _closest(name, ctx.command.list_commands(ctx))
        inside = "" if ctx.parent is None else f" in `{where}`"
        return f"no command {name!r}{inside}" + (_did_you_mean(matches) or f" {see}")
    if isinstance(exc, MissingParameter):
        return f"{_lower_first(exc.format_message().rstrip('.'))} (`{where} --help`)"
    if isinstance(exc, BadParameter):
        hint = exc.param_hint
        if hint is None and exc.param is not None:
            hint = "/".join(exc.param.opts) if isinstance(exc.param, TyperOption) else exc.param.display_name_raw
        elif isinstance(hint, list | tuple):
            hint = "/".join(hint)
        text = _lower_first(re.sub(r"^(Value error|Assertion failed), ", "", message).rstrip("."))
        extra = ""
        param = exc.param
        if param is not None and param.type_descriptor.is_choice:
            got = re.match(r"'(.*?)' is not one of", text)
            if got:
                choices = [str(c) for c in param.type_descriptor.choices]
                text = f"{got.group(1)!r} is not one of {', '.join(choices)}"
                extra = _did_you_mean(_closest(got.group(1), choices))
        return f"{str(hint).strip(chr(39))}: {text}{extra}"
    return _lower_first(message.rstrip(".")) + f" (`{where} --help`)"


def _lower_first(s: str) -> str:
    return s[:1].lower() + s[1:] if s[:2] != s[:2].upper() else s


def echo_usage_error(exc: Any) -> None:
    typer.echo(f"error: {usage_error_line(exc)}", err=True)
