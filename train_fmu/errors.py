"""Typed errors of the train FMU build and of its matrix export."""

from __future__ import annotations


class TrainFmuError(Exception):
    """Base class of the errors raised by ``train_fmu``."""


class FmuBuildError(TrainFmuError):
    """The FMU could not be built: bad argument, unreadable source or compiler failure."""


class MatrixExportError(TrainFmuError):
    """The model matrices could not be read from a built FMU."""
