"""Today's solver, frozen: the package ``continuum`` as of commit :data:`BASELINE` (before
issue 9: scipy BDF subclassed with LAPACK band LU through scipy's private attributes, the
unfused right-hand side), loaded from git as the package ``continuum_baseline``.

    from baseline import load; old = load(); old.solver.solve(case)

Only for benchmarks (``bench/continuum_speed.py``); needs the git history of the checkout.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import tempfile
from pathlib import Path

BASELINE = "a3782a1"          # last commit of continuum/ before issue 9
MODULES = ("rheology", "fd", "chebyshev", "model", "solver")
_ROOT = Path(__file__).resolve().parents[1]


def load():
    """Import the frozen ``continuum`` modules as ``continuum_baseline`` (a namespace)."""
    if "continuum_baseline.solver" not in sys.modules:
        tmp = Path(tempfile.mkdtemp(prefix="icidr_baseline_"))
        pkg = tmp / "continuum_baseline"
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
        for m in MODULES:
            try:
                text = subprocess.run(["git", "show", f"{BASELINE}:continuum/{m}.py"],
                                      cwd=_ROOT, check=True, capture_output=True,
                                      text=True).stdout
            except (OSError, subprocess.CalledProcessError) as e:
                raise SystemExit(f"bench baseline: cannot read continuum/{m}.py at "
                                 f"{BASELINE} from git ({e}); run from a git checkout")
            (pkg / f"{m}.py").write_text(text.replace("from continuum.",
                                                      "from continuum_baseline."))
        sys.path.insert(0, str(tmp))
    return importlib.import_module("continuum_baseline.solver")
