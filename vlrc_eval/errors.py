"""Error types. Leaf module: stdlib only.

Every input problem is a ``VlrcEvalError`` that also subclasses ``ValueError``; the CLI turns
it into one line on stderr (``error: ...``) and exit code 1. Messages follow one shape:
``<where>: expected <what>, found <what>. Fix: <how>``.
"""
from __future__ import annotations

from pathlib import Path


class VlrcEvalError(Exception):
    """Root of every error this toolkit raises on purpose."""


def _compose(where: str | None, expected: str | None, found: str | None, fix: str | None,
             message: str | None) -> str:
    parts = []
    if message:
        parts.append(message)
    else:
        body = []
        if expected is not None:
            body.append(f"expected {expected}")
        if found is not None:
            body.append(f"found {found}")
        parts.append(", ".join(body) if body else "invalid input")
    text = f"{where}: {parts[0]}" if where else parts[0]
    if fix:
        text = text.rstrip(".") + f". Fix: {fix}"
    return " ".join(text.split())  # one line, whatever the pieces held


class InputError(VlrcEvalError, ValueError):
    """A problem with what the user gave us (exit code 1)."""

    def __init__(self, message: str | None = None, *, where: str | Path | None = None,
                 expected: str | None = None, found: str | None = None,
                 fix: str | None = None, line: int | None = None):
        self.where = None if where is None else str(where)
        self.line = line
        self.expected, self.found, self.fix = expected, found, fix
        loc = self.where
        if loc is not None and line is not None:
            loc = f"{loc}:{line}"
        self.location = loc
        # the problem alone (no location, no fix), for reports that show those in their place
        self.detail = _compose(None, expected, found, None, message)
        super().__init__(_compose(loc, expected, found, fix, message))


class ShapeError(InputError):
    """An input array has the wrong shape, dtype or size, or holds NaN / inf where it must
    be finite (``_checks.check_finite``): either way the array is not what was expected."""


class FileFormatError(InputError):
    """A file is missing, unreadable or not in the expected format."""

    @property
    def path(self) -> str | None:
        return self.where


class ConventionError(InputError):
    """An input that reads fine but breaks a convention (non-rotation, world-to-camera, ...)."""


class ModelError(InputError):
    """An ONNX model or its sidecar disagrees with docs/design.md section 4."""


class SchemaError(InputError):
    """A result JSON of another schema or schema version."""


class NonFiniteError(InputError):
    """A number that came out NaN or inf (an error, never written as null)."""


class IncompatibleStateError(InputError):
    """Results that cannot be merged (other command, other configuration)."""


class ConfigError(InputError):
    """An option value or combination that cannot work (unknown preset, ...)."""
