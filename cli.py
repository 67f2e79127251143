#!/usr/bin/env python3
"""Top-level entry point: the same ``main()`` as the ``reachmap`` console script."""

import sys

from reachmap.cli import main

if __name__ == "__main__":
    sys.exit(main())
