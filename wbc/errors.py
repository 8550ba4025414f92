"""The project's own exceptions.

Every error a user can trigger with bad input is one of these, and its message
says what was wrong and what to fix.  They derive from the builtin exception a
Python user would try first (``ValueError``, ``KeyError``, ``RuntimeError``),
so ``except ValueError`` keeps working.

Hierarchy::

    WbcError
    ├── InputError (ValueError)            bad arrays handed to the library
    │   ├── ShapeError                     mismatched or wrong shapes
    │   ├── NonFiniteError                 NaN or inf anywhere
    │   └── CovarianceError                not symmetric, or not PSD
    ├── ConfigError (ValueError)           unknown solver / option / key, wrong type
    │   └── UnknownNameError (KeyError)    a name not in a registry (lists the valid ones)
    ├── SolverNotInstalledError (ImportError)
    ├── InfeasibleError (RuntimeError)     a QP with no solution; names the constraint set
    ├── SolverFailedError (RuntimeError)   a numerical backend gave up
    └── FileFormatError (ValueError)       a corrupt, truncated or future-version file
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator


class WbcError(Exception):
    """Base class of every exception raised on purpose by this project."""


class InputError(WbcError, ValueError):
    """An argument handed to the library is not acceptable."""


class ShapeError(InputError):
    """An array has the wrong number of dimensions or mismatched sizes."""


class NonFiniteError(InputError):
    """An array holds NaN or inf."""


class CovarianceError(InputError):
    """A covariance matrix is not symmetric or not positive semi-definite."""


class ConfigError(WbcError, ValueError):
    """A configuration (solver options, config file) is not valid."""


class UnknownNameError(ConfigError, KeyError):
    """A name is not in a registry; the message lists the valid names."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid) or '(none)'}")

    def __str__(self) -> str:  # KeyError would repr() the message otherwise
        return str(self.args[0])


class SolverNotInstalledError(WbcError, ImportError):
    """A QP solver was asked for by name but its Python package is missing."""


class InfeasibleError(WbcError, RuntimeError):
    """A QP has no solution; ``constraint_set`` names the set that cannot be met."""

    def __init__(self, message: str, constraint_set: str):
        self.constraint_set = constraint_set
        super().__init__(message)


class SolverFailedError(WbcError, RuntimeError):
    """A numerical backend returned no usable result for a reason other than infeasibility."""


class FileFormatError(WbcError, ValueError):
    """A file is truncated, corrupt, or written by a newer version of the format."""

    def __init__(self, path: object, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


@contextlib.contextmanager
def reading_file(path: object) -> Iterator[None]:
    """Opening ``path`` inside this block: the operating system's refusals become :class:`FileFormatError`
    naming the file (no such file, a directory, permission denied, any other ``OSError``)."""
    try:
        yield
    except FileNotFoundError:
        raise FileFormatError(path, "no such file") from None
    except IsADirectoryError:
        raise FileFormatError(path, "is a directory, not a file") from None
    except PermissionError:
        raise FileFormatError(path, "permission denied") from None
    except OSError as e:
        raise FileFormatError(path, f"cannot be read: {e.strerror or e}") from e
