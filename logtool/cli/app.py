"""The root command, its lazy subcommands, and the boundary between logtool and its user.

The root is a lazy command group, the pattern of click's "Lazily Loading
Subcommands": :class:`LazyGroup` overrides ``list_commands`` and ``get_command``,
listing the names of :data:`COMMANDS` and importing a command's module only when
that command is parsed, so that ``logtool --help``, ``logtool CMD --help`` and a
usage error cost the command line alone.  typer (0.28, pinned below 0.29, whose
pydantic import would add 0.13 s to a refused value) bundles its own click (not
importable as ``click``), so the group subclasses ``typer.core.TyperGroup``, the
class typer documents for ``Typer(cls=...)``; a command module's own one-command
:func:`command_app` is turned into its click command by ``typer.main.get_command``,
the public call typer documents for that.  No private name of typer is used.

Every command runs inside :meth:`LazyGroup.invoke`, which turns a
:class:`~logtool.errors.LogtoolError` (and an ``OSError`` from the file system)
into one line on stderr and exit code 1, and prints each warning the numerics
raised as one ``logtool: warning:`` line on stderr.  Set ``LOGTOOL_DEBUG=1``
to get the traceback instead.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import os
import re
import signal
import sys
import warnings

import typer
import typer.core
import typer.main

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

# Each command: its module and the attribute holding its one-command Typer (a group's
# Typer for ``fleet``), imported only when that command is parsed, so that
# ``logtool --help``, ``logtool CMD --help`` and a usage error cost typer alone, not
# numpy/scipy/pandas.  The one-line help here is what ``logtool --help`` lists.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("logtool.cli.inspect:app", "What is in a log: messages, channels, modes, releases, hovers."),
    "identify": ("logtool.cli.identify:app", "ARX, refined, FOPTD, DMC tuning and RLS models from flight logs."),
    "evaluate": ("logtool.cli.evaluate:app", "Replay the controllers on identified models and score the flights."),
    "report": ("logtool.cli.report:app", "The post-flight review as one HTML page with its figures."),
    "simulate": ("logtool.cli.simulate:app", "Fly a simulated load-drop flight and write it as a DataFlash log."),
    "reproduce": ("logtool.cli.reproduce:app", "The dissertation's checkable claims beside logtool's values."),
    "export": ("logtool.cli.export:app", "A model file's ARX model for python-control, scipy, MATLAB or JSON."),
    "fleet": ("logtool.cli.fleet:fleet_app", "Every flight of every vehicle: ingest, query and report a flight dataset."),
}

#: typer's name of a list type in the help (``<list[float]>``): an option shows its element (``<float>``)
_LIST = re.compile(r"<list\[(.*)\]>")


def _choices(param):
    """The :class:`~logtool.cli.choices.Choices` parser of an option (set by :class:`LogtoolCommand`), or None."""
    return getattr(param, "logtool_choices", None)


def _parsers(callback) -> dict:
    """``{parameter name: Choices}`` from a command function's ``typer.Option(..., parser=Choices(...))`` defaults."""
    from .choices import Choices

    found = {}
    for name, p in inspect.signature(callback).parameters.items():  # follows typer's wrapper to the function
        parser = getattr(p.default, "parser", None)
        if isinstance(parser, Choices):
            found[name] = parser
    return found


class _HelpFlag:
    """A ``--help`` whose value, when not given, is ``False`` (typer 0.29 leaves it ``None``; kept for it).

    typer checks every value but a plain boolean through pydantic, whose import
    (about 0.1 s) a ``--help`` or usage error would otherwise wait for.
    """

    def get_help_option(self, ctx):
        option = super().get_help_option(ctx)
        if option is not None and option.default is None:
            option.default = False
        return option


class LogtoolCommand(_HelpFlag, typer.core.TyperCommand):
    """A command whose help names its arguments in capitals and its fixed sets by their names.

    Arguments are ``LOGS`` (their metavar), without typer's ``<list[Path]>``; an option
    parsed by :class:`~logtool.cli.choices.Choices` shows ``<a|b|c>``, looked up when the
    help is shown (the controller table may have grown); a repeatable option shows its
    element type.  Only click's public hooks are used (``format_options``,
    ``Parameter.get_help_record``, ``Parameter.metavar``).
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        parsers = _parsers(self.callback) if self.callback is not None else {}
        for param in self.params:
            if param.param_type_name == "argument" and param.metavar is None:
                param.metavar = param.name.upper()
            if param.name in parsers:
                param.logtool_choices = parsers[param.name]

    def format_options(self, ctx, formatter) -> None:
        rows: dict[str, list] = {"argument": [], "option": []}
        for param in self.get_params(ctx):
            c = _choices(param)
            if c is not None:
                param.metavar = c.metavar()  # the table as it is now
            record = param.get_help_record(ctx)
            if record is None or param.param_type_name not in rows:
                continue
            name, text = record
            name = param.metavar if param.param_type_name == "argument" else _LIST.sub(r"<\1>", name)
            rows[param.param_type_name].append((name, text))
        for title, key in (("Arguments", "argument"), ("Options", "option")):
            if rows[key]:
                with formatter.section(title):
                    formatter.write_dl(rows[key])


class LogtoolGroup(_HelpFlag, typer.core.TyperGroup):
    """A group of commands (``fleet``) with the same ``--help`` as :class:`LogtoolCommand`."""


class _CommandApp(typer.Typer):
    """A Typer whose commands are :class:`LogtoolCommand` unless one says otherwise (typer's ``cls=``)."""

    def command(self, name=None, *, cls=None, **kwargs):
        return super().command(name, cls=cls or LogtoolCommand, **kwargs)


def command_app(**kwargs) -> typer.Typer:
    """The Typer of one command module (or of a group of commands, ``fleet``), as the root's settings.

    Plain click help (no rich panels), no completion options, no pretty tracebacks:
    the root's :class:`LazyGroup` formats every error as one line.
    """
    settings = dict(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None, cls=LogtoolGroup)
    return _CommandApp(**{**settings, **kwargs})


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


def load_command(name: str):
    """The click command of :data:`COMMANDS` ``name``: its module imported, its Typer turned into a command."""
    module_name, attribute = COMMANDS[name][0].split(":")
    with _quiet_interrupt():  # Ctrl-C while numpy & co. load: no traceback
        module = importlib.import_module(module_name)
    cmd = typer.main.get_command(getattr(module, attribute))
    cmd.name = name
    return cmd


def _usage_error(exc: typer.TyperException) -> bool:
    """A click usage error (exit 2, with the context it was raised in)."""
    return getattr(exc, "exit_code", None) == EXIT_USAGE and hasattr(exc, "ctx")


def _is_help(exc: typer.TyperException) -> bool:
    """click's "no arguments: show the help" (bare ``logtool``, ``logtool fleet``): its message is the help."""
    ctx = getattr(exc, "ctx", None)
    return ctx is not None and exc.format_message() == ctx.get_help()


class LazyGroup(LogtoolGroup):
    """The root command: :data:`COMMANDS`, each imported when it is parsed (click's lazy-loading pattern)."""

    def list_commands(self, ctx) -> list[str]:
        return list(COMMANDS) + [n for n in self.commands if n not in COMMANDS]

    def get_command(self, ctx, name: str):
        if name not in self.commands and name in COMMANDS:
            self.commands[name] = load_command(name)
        return self.commands.get(name)

    def format_commands(self, ctx, formatter) -> None:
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
        except typer.TyperException as exc:  # click's errors derive from it in typer's bundled click
            if _is_help(exc):  # as click does: the help, exit 2
                typer.echo(exc.format_message(), err=True)
                sys.exit(EXIT_USAGE)
            if _usage_error(exc):
                where = exc.ctx.command_path if exc.ctx is not None else PREFIX
                error_line(f"{exc.format_message()} (see '{where} --help')")
                sys.exit(EXIT_USAGE)
            error_line(exc.format_message())
            sys.exit(getattr(exc, "exit_code", EXIT_ERROR))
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
            # A file the garbage collector closes may belong to anything in the process
            # (a library's, a caller's): not a line about this command's input.
            warnings.filterwarnings("ignore", category=ResourceWarning)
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


def _version(value: bool) -> None:
    if value:
        from .. import __version__

        typer.echo(f"logtool {__version__}")
        raise typer.Exit()


app = typer.Typer(
    cls=LazyGroup,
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
