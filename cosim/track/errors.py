"""Typed errors of ``cosim.track``; messages name the parameter, file or row at fault."""

from __future__ import annotations

from cosim.errors import CosimError


class TrackError(CosimError, ValueError):
    """Base class of the track package's errors."""


class IrregularityError(TrackError):
    """An irregularity profile, spectrum or profile file that is invalid."""


class MotionError(TrackError):
    """A prescribed train motion with invalid parameters, or a position it never reaches."""
