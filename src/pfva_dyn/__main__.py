"""``python -m pfva_dyn``: the ``pfva`` command."""

import sys

from .cli import main

sys.exit(main())
