"""``python -m fds_planner.app`` (installed; ``python -m app`` in a checkout): the same as ``fds serve``."""

import sys

from fds_core.cli import main

if __name__ == "__main__":
    sys.exit(main(["serve", *sys.argv[1:]]))
