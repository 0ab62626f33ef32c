"""The typer application and the boundary between logtool and its user.

Every command runs inside :class:`_Group.invoke`, which turns a
:class:`~logtool.errors.LogtoolError` (and an ``OSError`` from the file system)
into one line on stderr and exit code 1, and prints each warning the numerics
raised as one ``logtool: warning:`` line on stderr.  Set ``LOGTOOL_DEBUG=1``
to get the traceback instead.
"""

from __future__ import annotations

import os
import sys
import warnings

import typer
import typer.core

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


class _Group(typer.core.TyperGroup):
    def invoke(self, ctx: typer.Context):
        debug = os.environ.get("LOGTOOL_DEBUG") == "1"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            # Warnings from third-party numerics stay quiet unless they are ours.
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            warnings.filterwarnings("ignore", category=FutureWarning)
            try:
                return super().invoke(ctx)
            except (typer.Exit, typer.Abort, typer.TyperException):
                raise
            except LogtoolError as exc:
                if debug:
                    raise
                # warnings first, so that the error is the last line
                _flush_warnings(caught, str(exc))
                error_line(str(exc))
                raise typer.Exit(1) from None
            except OSError as exc:
                if debug:
                    raise
                name = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
                _flush_warnings(caught)
                error_line(f"{name}{exc.strerror or exc}")
                raise typer.Exit(1) from None
            except KeyboardInterrupt:
                # quietly, as a shell command does; temporary files were removed on the way out
                caught.clear()
                raise typer.Exit(130) from None
            except Exception as exc:  # a bug: still one line, with a way to see more
                if debug:
                    raise
                _flush_warnings(caught)
                error_line(
                    f"internal error: {type(exc).__name__}: {exc} "
                    "(set LOGTOOL_DEBUG=1 for the traceback and please report it)"
                )
                raise typer.Exit(2) from None
            finally:
                _flush_warnings(caught)


app = typer.Typer(
    cls=_Group,
    help="Post-flight review of ArduPilot delivery-quadrotor flights.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def stderr_is_terminal() -> bool:
    return sys.stderr.isatty()
