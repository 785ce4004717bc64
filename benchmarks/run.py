"""Run the pfva-dyn benchmarks: ``python benchmarks/run.py [--quick] [--out DIR]``.

The same runner as ``pfva bench``; see benchmarks/README.md and :mod:`pfva_dyn.bench`.
"""

from __future__ import annotations

import sys

from pfva_dyn.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
