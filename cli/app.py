"""The ``sgim-repro`` Typer application: one module per command group, joined here.

Every command runs under one handler (:class:`_App`): SIGINT and SIGTERM raise
:class:`~sgim_repro.cli.common.Interrupted` (so cleanup paths run; a command that was not done says
``interrupted by SIGTERM`` and exits 128 + the signal); an exception that comes from the user's input or a
damaged file (a missing, unreadable or malformed path, a bad config or archive) becomes one line
``error: ...`` and exit 2; any other exception is reported in one line as a bug, exit 70. ``--debug`` (or
``SGIM_REPRO_DEBUG=1``) shows the traceback instead.
"""

from __future__ import annotations

import contextlib
import os
from typing import Annotated

import typer
from typer.core import TyperGroup
from typer.exceptions import TyperException

from . import config, dataset, env, sweep
from .archive import inspect_command, verify_command
from .common import describe_error, fail, handle_signals
from .figures import cache_app, claims_command, figure_command, report_command
from .run import run_command
from .teach import teach_command
from .view import view_command

#: exit status of an unexpected exception (a bug, not the user's input): sysexits' EX_SOFTWARE
EXIT_BUG = 70


class _App(TyperGroup):
    """The top-level group: signals as exceptions, and one line (never a traceback) for an error."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """Click's main with our help (:func:`~sgim_repro.cli.helptext.tidy`) and a usage error in one line:
        ``error: ...`` on stderr, exit 2 (Typer would draw a boxed panel under the usage)."""
        import sys

        from typer._click.exceptions import ClickException, NoArgsIsHelpError

        from .helptext import echo_usage_error, tidy

        tidy(self, tuple(self.context_settings.get("help_option_names", ("--help",))))
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except NoArgsIsHelpError as exc:
            typer.echo(exc.ctx.get_help())
            sys.exit(0)
        except ClickException as exc:
            echo_usage_error(exc)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx):
        debug = bool(ctx.params.get("debug")) or os.environ.get("SGIM_REPRO_DEBUG", "") not in ("", "0")
        with handle_signals():
            try:
                return super().invoke(ctx)
            except (typer.Exit, typer.Abort, TyperException):  # --help, usage errors, fail(): typer's own
                raise
            except KeyboardInterrupt as exc:
                if debug:
                    raise
                import signal

                signum = getattr(exc, "signum", signal.SIGINT)
                fail(f"interrupted by {signal.Signals(signum).name}", 128 + signum)
            except BrokenPipeError:  # stdout closed early (`sgim-repro ... | head`): stop quietly, as cat does
                import signal
                import sys

                with contextlib.suppress(OSError):
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                raise typer.Exit(128 + signal.SIGPIPE) from None
            except Exception as exc:
                if debug:
                    raise
                line = describe_error(exc)
                if line is None:
                    fail(
                        f"unexpected {type(exc).__name__}: {exc} (a bug: please report it; --debug shows the traceback)",
                        EXIT_BUG,
                    )
                fail(line.replace("\n", " "))


EXIT_CODES = (
    "Exit codes: 0 ok; 1 a finding (a claim its protocol expects that fails: claims --protocol paper exits 1, "
    "claims 3, 4, 7 and 8 failing; a run that does not reproduce; an environment check that fails); 2 an error in the input (a bad option, config, file or archive); 70 a bug; 128 + N "
    "stopped by signal N (130 Ctrl-C, 143 SIGTERM). Messages and progress go to stderr, results to stdout."
)

app = typer.Typer(
    name="sgim-repro",
    help="SGIM-ACTS reproduction toolkit: the world, its teachers and benchmark, the learners and their runs.",
    epilog=EXIT_CODES,
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    cls=_App,
)


def _version(value: bool) -> None:
    if value:
        from sgim_repro import __version__
        from sgim_repro.events import SCHEMA_VERSION

        typer.echo(f"sgim-repro {__version__} (record schema {SCHEMA_VERSION})")
        raise typer.Exit()


@app.callback()
def _options(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show the Python traceback of an error instead of one line.")
    ] = False,
    version: Annotated[
        bool,
        typer.Option("--version", "-V", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    pass  # read by _App.invoke


app.add_typer(env.app, name="env")
app.add_typer(config.app, name="config")
app.command("run")(run_command)
app.command("inspect")(inspect_command)
app.command("verify")(verify_command)
app.command("view")(view_command)
app.command("teach")(teach_command)
app.command("figure")(figure_command)
app.command("claims")(claims_command)
app.command("report")(report_command)
app.add_typer(cache_app, name="cache")
app.add_typer(dataset.app, name="dataset")
app.add_typer(sweep.app, name="sweep")


#: the epilog of every command's --help (the top-level one says more)
COMMAND_EXIT_CODES = (
    "Exit codes: 0 ok; 1 a finding (a failing claim, check or verification); 2 an error in the input, one line "
    "'error: ...'; 130/143 stopped by Ctrl-C/SIGTERM (sgim-repro --help). Results go to stdout, messages and "
    "progress to stderr."
)


def _with_exit_codes(typer_app: typer.Typer) -> None:
    """Give every leaf command of ``typer_app`` (and its groups) the exit-code epilog, unless it has its own."""
    for info in typer_app.registered_commands:
        if info.epilog is None:
            info.epilog = COMMAND_EXIT_CODES
    for group in typer_app.registered_groups:
        _with_exit_codes(group.typer_instance)


_with_exit_codes(app)


def main() -> None:
    """Console-script entry point."""
    app()
