"""The exceptions and warnings logtool raises at its boundary.

Every error a user can cause (a bad file, a bad option, a model that cannot be
identified) is a :class:`LogtoolError`; its message is the one line the CLI
prints, naming the value received and what was expected.  Recoverable
numerical trouble (ill-conditioning, an unstable model) is a
:class:`NumericalWarning`, which the CLI shows on stderr and goes on.
"""

from __future__ import annotations

import os
from pathlib import Path


class LogtoolError(Exception):
    """Base class of every error logtool reports to its user."""


class LogFormatError(LogtoolError, ValueError):
    """A file is missing, is not a log, or is damaged beyond reading."""


class ChannelError(LogtoolError, KeyError):
    """A message type or channel the log does not have."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class IdentificationError(LogtoolError, ValueError):
    """Data that cannot give a model (too short, no excitation, bad segment)."""


class ConfigError(LogtoolError, ValueError):
    """An invalid option or parameter (for instance c > p, r < 0)."""


class SchemaError(LogtoolError, ValueError):
    """A results or model file of another kind or schema version."""


class OutputError(LogtoolError, OSError):
    """An output path that cannot be written."""


class LogtoolWarning(UserWarning):
    """Base class of logtool's warnings; the CLI prints them on stderr."""


class LogDamageWarning(LogtoolWarning):
    """Bytes of a log were skipped (truncation, garbage, unknown message ids)."""


class NumericalWarning(LogtoolWarning):
    """Recoverable numerical trouble: ill-conditioning, an unstable model."""


def about(path: str | os.PathLike, message: object) -> str:
    """``message`` about the file ``path``, prefixed with it unless it names the file already.

    Errors raised by the readers start with the file's path; a caller that
    reports several files adds it only when it is missing, so that no message
    names one file twice ("fake.bin: fake.bin: ...").
    """
    text = str(message)
    full = str(path)
    name = Path(full).name
    if full in text or (name and name in text):
        return text
    return f"{full}: {text}"
