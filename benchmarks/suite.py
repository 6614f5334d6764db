"""The map suite in one command: every scenario of ``benchmarks/suite/`` and the two built-ins,
FI, every AS encoder method and U on the same simulations, one table with wall time.

    python benchmarks/suite.py [--sims 100] [--jobs 2] [--json PATH] [--quick]

Same as ``commap suite``.
"""

from __future__ import annotations

import sys

from tools.cli import main

if __name__ == "__main__":
    sys.exit(main(["suite", *sys.argv[1:]]))
