"""`python -m spherekit …`: the `spherekit` command line (see `spherekit.cli`)."""

from spherekit.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
