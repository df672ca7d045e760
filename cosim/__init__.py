"""Train-bridge interaction co-simulation: master algorithm, contact, scenarios, CLI."""

__version__ = "0.1.0"
