"""``python -m pfva_dyn.bench``: the benchmarks (same options as ``pfva bench``)."""

import sys

from .runner import main

sys.exit(main())
