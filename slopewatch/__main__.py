"""``python -m slopewatch``: the ``slopewatch`` command (how child processes are started)."""

from slopewatch.cli import main

if __name__ == "__main__":
    main()
