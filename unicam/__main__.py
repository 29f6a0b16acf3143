"""``python -m unicam``: the command line, the same as the ``unicam`` console script."""

from unicam.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
