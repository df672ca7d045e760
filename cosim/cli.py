"""Command-line interface (placeholder; filled in by the foundation work)."""


def main() -> None:
    """Entry point of the ``cosim`` console script."""
    raise SystemExit("cosim CLI is being written")
