"""``pfva --version`` and ``pfva diagnose --help`` import only what they need.

Timing belongs in benchmarks; what is asserted here is the cause of a slow start: the heavy
libraries (numpy, Pinocchio, matplotlib, SciPy, Dask, pandas, meshcat) are not imported.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("numpy", "pinocchio", "matplotlib", "scipy", "dask", "pandas", "meshcat")

PROBE = """
import sys
from pfva_dyn.cli import main
try:
    main({argv!r})
except SystemExit as e:
    code = e.code
print("IMPORTED", sorted(m for m in {heavy!r} if m in sys.modules), "EXIT", code)
"""


@pytest.mark.parametrize("argv", [["--version"], ["diagnose", "--help"], ["--help"],
                                  ["view", "--help"]])
def test_start_imports_no_heavy_library(argv):
    out = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv, heavy=HEAVY)],
                         capture_output=True, text=True, check=True).stdout
    assert "IMPORTED [] EXIT 0" in out, out


def test_import_pfva_dyn_is_lazy_and_names_still_resolve():
    code = ("import sys, pfva_dyn; assert 'numpy' not in sys.modules; "
            "from pfva_dyn import PFVA, arm3r, dynamics, metrics, resolve_robot; "
            "print(arm3r.robot(case=3).transmission.rsf.tolist(), "
            "sorted(set(pfva_dyn.__all__) - set(dir(pfva_dyn))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[255.4, 24.3, 1.0] []"


def test_unknown_attribute_is_an_attribute_error():
    import pfva_dyn

    with pytest.raises(AttributeError, match="no attribute 'dynamcs'"):
        pfva_dyn.dynamcs  # noqa: B018
