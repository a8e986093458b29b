"""preflab.algorithms stays light: numpy only at import time."""

from __future__ import annotations

import subprocess
import sys


def test_importing_the_core_does_not_pull_in_heavy_libraries():
    code = (
        "import sys, preflab.algorithms; "
        "bad = [m for m in ('sklearn', 'scipy.stats', 'scipy', 'torch', 'fastapi', 'sqlalchemy') "
        "if m in sys.modules]; print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
