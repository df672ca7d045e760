"""Typed errors of ``cosim.contact``; messages name the parameter and quote the bad value."""

from __future__ import annotations

from cosim.errors import CosimError


class ContactError(CosimError, ValueError):
    """A contact law or contact-loss recorder given invalid parameters or inputs."""
