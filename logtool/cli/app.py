"""The typer application and the boundary between logtool and its user.

Every command runs inside :class:`_Group.invoke`, which turns a
:class:`~logtool.errors.LogtoolError` (and an ``OSError`` from the file system)
into one line on stderr and exit code 1, and prints each warning the numerics
raised as one ``logtool: warning:`` line on stderr.  Set ``LOGTOOL_DEBUG=1``
to get the traceback instead.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import signal
import sys
import warnings

import typer
import typer.core
import typer.main

# typer re-exports none of click's usage errors; its bundled click is where they live.
from typer._click import exceptions as _click_errors

from ..errors import LogtoolError

PREFIX = "logtool"


def error_line(message: str) -> None:
    """Print one diagnostic line on stderr."""
    text = " ".join(str(message).split())  # one line, whatever the message held
    typer.echo(f"{PREFIX}: error: {text}", err=True)


def warning_line(message: str) -> None:
    text = " ".join(str(message).split())
    typer.echo(f"{PREFIX}: warning: {text}", err=True)


def _flush_warnings(caught, error: str = "") -> None:
    """Print each distinct warning once; one the error line already says is left out."""
    seen = set()
    for w in caught:
        msg = str(w.message)
        if msg in seen or (error and " ".join(msg.split()) in " ".join(error.split())):
            continue
        seen.add(msg)
        warning_line(msg)
    caught.clear()


# Internal errors (a bug in logtool) exit with EX_SOFTWARE from sysexits.h, apart
# from usage errors (2) and the errors a user can cause (1); Ctrl-C exits 130.
EXIT_ERROR, EXIT_USAGE, EXIT_INTERNAL, EXIT_INTERRUPTED = 1, 2, 70, 130

# Each command's module, imported only when that command runs, so that
# ``logtool --help`` and a usage error cost typer alone, not numpy/scipy/pandas.
# The one-line help here is what ``logtool --help`` lists.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("logtool.cli.inspect", "What is in a log: messages, channels, modes, releases, hovers."),
    "identify": ("logtool.cli.identify", "ARX, refined, FOPTD, DMC tuning and RLS models from flight logs."),
    "evaluate": ("logtool.cli.evaluate", "Replay the controllers on identified models and score the flights."),
    "report": ("logtool.cli.report", "The post-flight review as one HTML page with its figures."),
    "simulate": ("logtool.cli.simulate", "Fly a simulated load-drop flight and write it as a DataFlash log."),
    "reproduce": ("logtool.cli.reproduce", "The dissertation's checkable claims beside logtool's values."),
    "fleet": ("logtool.cli.fleet", "Every flight of every vehicle: ingest, query and report a flight dataset."),
}


_LIST = re.compile(r"<list\[(.*)\]>")


def _plain_metavars(cmd) -> None:
    """Arguments named in capitals (``LOGS...``), without typer's ``<list[Path]>`` type."""
    if getattr(cmd, "_logtool_metavars", False):
        return
    cmd._logtool_metavars = True
    for param in getattr(cmd, "params", ()):
        if isinstance(param, typer.core.TyperArgument) and param.metavar is None:
            param.metavar = param.name.upper()
            param.display_type_rich = lambda ctx: None  # the name says what it is
        elif isinstance(param, typer.core.TyperOption) and param.metavar is None and _choices(param) is not None:
            # a fixed set (cli/choices.py): the names as they are when the help is shown
            param.display_type_rich = lambda ctx, _c=_choices(param): _c.metavar()
        elif isinstance(param, typer.core.TyperOption) and param.metavar is None:
            # a repeatable option shows its element type: <float>, not <list[float]>
            shown = param.display_type_rich
            param.display_type_rich = lambda ctx, _shown=shown: _LIST.sub(r"<\1>", _shown(ctx) or "") or None


def _choices(param):
    """The :class:`~logtool.cli.choices.Choices` parser of an option, or None."""
    info = getattr(getattr(param, "type_descriptor", None), "parameter_info", None)
    parser = getattr(info, "parser", None)
    return parser if hasattr(parser, "metavar") and hasattr(parser, "values") else None


@contextlib.contextmanager
def _quiet_interrupt():
    """Ctrl-C exits at once with 130 (nothing is written yet), instead of a traceback from an import."""
    from .. import _interrupted_while_starting

    try:
        previous = signal.signal(signal.SIGINT, _interrupted_while_starting)
    except ValueError:  # not the main thread: leave the handler alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Group(typer.core.TyperGroup):
    def list_commands(self, ctx: typer.Context) -> list[str]:
        return list(COMMANDS) + [n for n in super().list_commands(ctx) if n not in COMMANDS]

    def get_command(self, ctx: typer.Context, name: str):
        cmd = super().get_command(ctx, name)
        if cmd is None and name in COMMANDS:
            with _quiet_interrupt():  # Ctrl-C while numpy & co. load: no traceback
                importlib.import_module(COMMANDS[name][0])  # registers itself on ``app``
            cmd = _built(name)
            if cmd is not None:
                self.add_command(cmd, name)
        # also a command typer built itself (its module imported before this run)
        for c in [cmd, *getattr(cmd, "commands", {}).values()] if cmd is not None else ():
            _plain_metavars(c)
        return cmd

    def format_commands(self, ctx: typer.Context, formatter) -> None:
        # the table's one-line help: listing the commands imports none of them
        rows = [(n, COMMANDS[n][1]) for n in COMMANDS]
        rows += [(n, c.get_short_help_str(60)) for n, c in self.commands.items() if n not in COMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _click_errors.NoArgsIsHelpError as exc:  # bare ``logtool``: the help, as click does
            exc.show()
            sys.exit(EXIT_USAGE)
        except _click_errors.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else PREFIX
            error_line(f"{exc.format_message()} (see '{where} --help')")
            sys.exit(EXIT_USAGE)
        except _click_errors.ClickException as exc:
            error_line(exc.format_message())
            sys.exit(exc.exit_code)
        except typer.Abort:
            sys.exit(EXIT_INTERRUPTED)
        except BrokenPipeError:
            _quiet_pipe()
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx: typer.Context):
        debug = os.environ.get("LOGTOOL_DEBUG") == "1"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            # Warnings from third-party numerics stay quiet unless they are ours.
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            warnings.filterwarnings("ignore", category=FutureWarning)
            try:
                return super().invoke(ctx)
            except (typer.Exit, typer.Abort, typer.TyperException, BrokenPipeError):
                raise
            except LogtoolError as exc:
                if debug:
                    raise
                # warnings first, so that the error is the last line
                _flush_warnings(caught, str(exc))
                error_line(str(exc))
                raise typer.Exit(EXIT_ERROR) from None
            except OSError as exc:
                if debug:
                    raise
                name = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
                _flush_warnings(caught)
                error_line(f"{name}{exc.strerror or exc}")
                raise typer.Exit(EXIT_ERROR) from None
            except KeyboardInterrupt:
                # quietly, as a shell command does; temporary files were removed on the way out
                caught.clear()
                raise typer.Exit(EXIT_INTERRUPTED) from None
            except Exception as exc:  # a bug: still one line, with a way to see more
                if debug:
                    raise
                _flush_warnings(caught)
                error_line(
                    f"internal error: {type(exc).__name__}: {exc} "
                    "(set LOGTOOL_DEBUG=1 for the traceback and please report it)"
                )
                raise typer.Exit(EXIT_INTERNAL) from None
            finally:
                _flush_warnings(caught)


def _quiet_pipe() -> None:
    """The reader of stdout went away (``logtool ... | head``): stop without a word."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (a test runner's buffer)
        pass
    sys.exit(EXIT_ERROR)


def _built(name: str):
    """The click command of a lazily imported module's registration on :data:`app`."""
    for info in app.registered_commands:
        if (info.name or info.callback.__name__.replace("_", "-")) == name:
            cmd = typer.main.get_command_from_info(
                info, pretty_exceptions_short=app.pretty_exceptions_short, rich_markup_mode=app.rich_markup_mode)
            return cmd
    for info in app.registered_groups:
        if info.name == name:
            grp = typer.main.get_group_from_info(
                info, pretty_exceptions_short=app.pretty_exceptions_short,
                rich_markup_mode=app.rich_markup_mode, suggest_commands=app.suggest_commands)
            return grp
    return None


def _version(value: bool) -> None:
    if value:
        from .. import __version__

        typer.echo(f"logtool {__version__}")
        raise typer.Exit()


app = typer.Typer(
    cls=_Group,
    help="Post-flight review of ArduPilot delivery-quadrotor flights.\n\n"
         "Example: logtool identify flight.bin --out flight.model.json",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain click help and errors: flags without <bool>, a usage error in one line
    rich_markup_mode=None,
)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print logtool's version and exit."),
) -> None:
    """Post-flight review of ArduPilot delivery-quadrotor flights."""


def stderr_is_terminal() -> bool:
    return sys.stderr.isatty()
