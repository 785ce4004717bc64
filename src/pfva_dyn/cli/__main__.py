"""``python -m pfva_dyn.cli``: the ``pfva`` command (as ``python -m pfva_dyn``)."""

import sys

from . import main

sys.exit(main())
