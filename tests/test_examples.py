"""The Python API: the example of docs/python-api.md is examples/python_api.py, run here as a
user would; every public name listed there exists."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_python_api_example_runs(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, str(ROOT / "examples/python_api.py"), str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "DEM: 2/2 repeats finished" in r.stdout
    assert "coarse-grained: 2 repeats, 5 times, 3 bins" in r.stdout
    m = re.search(r"largest relative error ([0-9.]+) %", r.stdout)
    assert m and 0 < float(m.group(1)) < 100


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
