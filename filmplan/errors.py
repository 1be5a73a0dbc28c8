"""The one exception hierarchy of filmplan.

``FilmplanError`` is the root. Bad input raises :class:`SceneError` (also a
``ValueError``) with a one-line message that names the file, the key and the rule.
Problems without an answer raise :class:`InfeasibleError`; a failing solver library
raises :class:`BackendError`. Time limits are never exceptions: they are a ``status``
on a usable result.
"""

from __future__ import annotations

__all__ = ["FilmplanError", "SceneError", "InfeasibleError", "BackendError"]


class FilmplanError(Exception):
    """Root of every error filmplan raises on purpose."""


class SceneError(FilmplanError, ValueError):
    """A scene (or other input file) breaks a rule of its format.

    The message is one line: ``<file>: <key> <what is wrong>``.
    """


class InfeasibleError(FilmplanError):
    """The problem, as posed, has no solution (e.g. a start that no move can leave)."""


class BackendError(FilmplanError):
    """A solver library (HiGHS, OSQP, Ipopt, FCL, OMPL) failed or is missing."""
