"""The default install takes the fast path where wheels exist: numba and scikit-sundae are
dependencies with environment markers (pyproject.toml); elsewhere the scipy/numpy fallback
runs (tested in test_continuum_jit.py with ICIDR_JIT=0 and test_continuum_io.py with CVODE
forced off). The old extras cvode and jit still install."""

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def env(system, machine, python="3.12", impl="CPython"):
    return {"sys_platform": system, "platform_machine": machine, "python_version": python,
            "platform_python_implementation": impl}


# (environment, numba installed, scikit-sundae installed): where wheels exist
WHEELS = [
    (env("linux", "x86_64"), True, True),
    (env("linux", "aarch64"), True, False),  # no scikit-sundae wheel for Linux aarch64
    (env("darwin", "arm64"), True, True),
    (env("darwin", "x86_64", "3.11"), True, True),
    (env("win32", "AMD64", "3.14"), True, True),
    (env("win32", "ARM64"), False, False),
    (env("linux", "x86_64", "3.15"), False, False),  # no wheels yet
    (env("linux", "x86_64", impl="PyPy"), False, False),
]


@pytest.mark.parametrize("where, numba, sundae", WHEELS)
def test_fast_path_dependencies_follow_the_wheels(where, numba, sundae):
    reqs = {r.name: r for r in map(Requirement, PROJECT["dependencies"])}
    assert reqs["numba"].marker.evaluate(where) is numba
    assert reqs["scikit-sundae"].marker.evaluate(where) is sundae
    assert all(r.marker is None for n, r in reqs.items() if n not in ("numba", "scikit-sundae"))


def test_old_extras_still_install_and_add_nothing():
    extras = PROJECT["optional-dependencies"]
    assert extras["cvode"] == [] and extras["jit"] == []
    assert "docs" in extras and any(r.startswith("mkdocs") for r in extras["docs"])
