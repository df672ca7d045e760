"""Train-bridge interaction co-simulation: master algorithm, contact, scenarios, CLI.

The Python API (docs/python-api.md) is :func:`run`, :func:`run_seeds`, :func:`load` and
:func:`validate`, from :mod:`cosim.api`; they are imported on first use, so ``import cosim``
stays cheap.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

__all__ = ["__version__", "load", "run", "run_seeds", "validate"]


def __getattr__(name: str) -> Any:
    if name in ("run", "run_seeds", "load", "validate"):
        from cosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
