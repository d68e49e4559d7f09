"""Exceptions raised by the parasat renderer, CLI and image I/O.

Every error a user can cause (a bad scene, an unwritable output path) is one of
these, with a message that says what to change.
"""
from __future__ import annotations


class ParasatError(Exception):
    """Base class of every parasat error."""


class SceneError(ParasatError, ValueError):
    """The scene cannot be rendered as given (bad camera, mesh, material or light).

    A :class:`ValueError` subclass, so ``except ValueError`` also catches it.
    """


class OutputError(ParasatError, OSError):
    """An output file could not be written (the message names the path).

    An :class:`OSError` subclass. When it is raised, no partial file was left
    behind and an existing file at that path was not modified.
    """


class RenderWorkerError(ParasatError, RuntimeError):
    """A worker process sharing a render's tiles (:mod:`parasat.forked`) ended before
    finishing its tile (killed, e.g. out of memory). Nothing was written."""
