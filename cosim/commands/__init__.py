"""Subcommands of the ``cosim`` CLI, one module per topic (registered in cosim/cli.py)."""
