"""The Python API: the example of docs/python-api.md is examples/python_api.py, run here as a
user would; every public name listed there exists."""

import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_python_api_example_runs(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, str(ROOT / "examples/python_api.py"), str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "DEM: 2/2 repeats finished" in r.stdout
    assert "coarse-grained: 2 repeats, 5 times, 3 bins" in r.stdout
    m = re.search(r"largest relative error ([0-9.]+) % \((\w+) at t = ([0-9.]+)\)", r.stdout)
    assert m, r.stdout
    # the same script in this process (its DEM repeats are reused): its objects
    argv, sys.argv = sys.argv, ["python_api.py", str(tmp_path)]
    try:
        g = runpy.run_path(str(ROOT / "examples/python_api.py"))
    finally:
        sys.argv = argv
    table, ens = g["table"], g["ens"]
    worst, field, t = table.worst
    assert (f"{100 * worst:.2f}", field, float(m.group(3))) == (m.group(1), m.group(2), t)
    # At this size (2 repeats of 100 disks) DEM and iCIDR differ by the DEM's fluctuations:
    # at every output time each field's largest error is within 3 times the largest spread
    # of the repeats (plus 0.005 for the nz = 41 grid and 2-unit bins). A comparison at the
    # wrong time, a flipped w or a wrong scale breaks it.
    for name in ("phi", "u", "w"):
        err = table.max_err[name] * table.scales[name]
        spread = np.nanmax(ens.std[name], axis=1)
        assert np.all(err <= 3 * spread + 0.005), (name, err, spread)


def test_docs_example_is_the_script_and_public_names_exist():
    import importlib

    readme = (ROOT / "docs" / "python-api.md").read_text()
    script = (ROOT / "examples/python_api.py").read_text()
    block = readme.split("<!-- api-example:begin -->")[1].split("<!-- api-example:end -->")[0]
    code = block.split("```python\n")[1].split("```")[0]
    body = script.split('"""', 2)[2].strip()
    assert code.strip() == body  # the page shows exactly the tested script
    names = readme.split("<!-- api-names:begin -->")[1].split("<!-- api-names:end -->")[0]
    first_cells = [ln.split("|")[1] for ln in names.splitlines() if ln.startswith("| `")]
    listed = [n for c in first_cells for n in re.findall(r"`([\w.]+)`", c)]
    assert len(listed) >= 10
    for dotted in listed:
        mod, _, attr = dotted.rpartition(".")
        assert hasattr(importlib.import_module(mod), attr), dotted
    used = set(re.findall(r"from (\w+) import ([\w, ]+)", body))
    for mod, attrs in used:
        if mod in ("sys", "pathlib"):
            continue
        for a in attrs.split(","):
            assert f"{mod}.{a.strip()}" in listed, (mod, a)
