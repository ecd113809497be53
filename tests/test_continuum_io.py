"""profiles.nc round trip, xarray readability, the command line."""

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import continuum.integrators as integrators
from continuum import solve
from continuum.integrators import INTEGRATORS, cvode_available
from continuum.io import read_profiles, solve_cached, write_profiles
from icidr.case import load_case
from icidr.cli import main

BACKENDS = [pytest.param(name, marks=pytest.mark.skipif(
    name == "cvode" and not cvode_available(), reason="scikit-sundae not installed"))
    for name in INTEGRATORS]



def small(*extra):
    return load_case(None, ["continuum.nz=21", "continuum.t_end=1.0", "continuum.n_outputs=5",
                            *extra])


@pytest.mark.parametrize("integrator", BACKENDS)
def test_roundtrip_and_xarray(tmp_path, integrator):
    s = solve(small(f"continuum.integrator={integrator}"))
    p = tmp_path / "profiles.nc"
    write_profiles(s, p)
    r = read_profiles(p)
    assert r.status == "finished" and r.t_end == 1.0 and r.integrator == integrator
    for f in ("t", "z", "phi", "u", "w"):
        assert np.array_equal(getattr(r, f), getattr(s, f))
    assert set(s.diagnostics) <= set(r.diagnostics)
    assert r.case.to_dict() == s.case.to_dict()
    ds = xr.open_dataset(p)
    assert ds["phi"].dims == ("t", "z") and ds.attrs["status"] == "finished"
    assert float(ds.attrs["t_end"]) == 1.0 and "numpy" in ds.attrs["versions"]
    assert "w_max" in ds and "[continuum]" in ds.attrs["case"]
    assert ds.attrs["integrator"] == integrator
    ds.close()


@pytest.mark.parametrize("integrator", BACKENDS)
def test_blow_up_is_written_with_t_star(tmp_path, integrator):
    s = solve(load_case(None, ["continuum.rheology=muI", "initial.kind=gaussian_w",
                               "continuum.scheme=chebyshev", "continuum.nz=101",
                               "continuum.t_end=0.5", f"continuum.integrator={integrator}"]))
    write_profiles(s, tmp_path / "p.nc")
    r = read_profiles(tmp_path / "p.nc")
    assert r.status == "blew_up" and r.t_end == s.t_end and r.t[-1] <= r.t_end
    assert np.all(np.isfinite(r.last_state["w"]))


def test_cli_continuum_writes_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["continuum", "fig7_icidr", "--set", "continuum.nz=21", "--set",
            "continuum.t_end=0.5", "--out", str(out)]
    assert main(args) == 0
    assert (out / "profiles.nc").exists()
    assert main(args) == 0
    assert "already computed" in capsys.readouterr().out


def test_cli_bad_override_is_one_clear_line(capsys):
    assert main(["continuum", "fig7_icidr", "--set", "continuum.scheme=spectral"]) == 2
    err = capsys.readouterr().err
    assert "continuum.scheme" in err and "spectral" in err and "'chebyshev'" in err


def test_cli_sweep_and_stability(tmp_path, capsys):
    assert main(["sweep", "--nz", "47,81", "--out", str(tmp_path / "sw")]) == 0
    text = (tmp_path / "sw" / "sweep.csv").read_text().splitlines()
    assert text[0] == "nz,status,t_end" and text[1].startswith("47,finished")
    assert text[2].startswith("81,blew_up")
    assert main(["stability", "fig3_muI", "--out", str(tmp_path / "st")]) == 0
    st = np.genfromtxt(tmp_path / "st" / "stability.csv", delimiter=",", names=True)
    assert len(st) == 201  # every node of the Figure 3 state
    # (A 4): mu(I),Phi(I) is ill-posed exactly where chi > 0, somewhere in the bump (3.16);
    # iCIDR's Lambda (growth over xi^2 at large xi) is ~0 everywhere: well posed
    assert np.array_equal(st["Lambda_muI"] > 0, st["chi"] > 0)
    assert 0 < (st["chi"] > 0).sum() < 201
    assert st["Lambda_muI"].max() > 1 and np.abs(st["Lambda_icidr"]).max() < 1e-6


def test_cli_converge_prints_orders(tmp_path, capsys):
    assert main(["converge", "fig6_icidr", "--nz", "21,41,81", "--set", "continuum.t_end=1.0",
                 "--set", "continuum.output_times=[0.5, 1.0]", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "errors vs Nz = 81" in out and (tmp_path / "converge.csv").exists()
    rows = (tmp_path / "converge.csv").read_text().splitlines()
    assert rows[0].startswith("nz,h,status,phi,u,w") and len(rows) == 3


@pytest.mark.skipif(not cvode_available(), reason="scikit-sundae not installed")
def test_cache_key_is_the_integrator_that_runs(tmp_path, monkeypatch, capsys):
    """Without scikit-sundae a 'cvode' case runs scipy (one notice) and is stored as such;
    once CVODE is available again that file is recomputed, not reused."""
    case, path = small(), tmp_path / "p.nc"
    monkeypatch.setattr(integrators, "cvode_available", lambda: False)
    monkeypatch.setattr(integrators, "_notice_given", False)
    a = solve_cached(case, path, log=None)
    solve(case)
    err = capsys.readouterr().err
    assert a.integrator == "scipy" and err.count("scikit-sundae not installed") == 1
    assert read_profiles(path).integrator == "scipy"
    assert solve_cached(case, path, log=print).integrator == "scipy"   # reused
    assert "already computed" in capsys.readouterr().out
    monkeypatch.setattr(integrators, "cvode_available", lambda: True)
    b = solve_cached(case, path, log=print)
    assert b.integrator == "cvode" and "already computed" not in capsys.readouterr().out
    assert read_profiles(path).integrator == "cvode"


def test_cache_key_is_the_code_of_the_solver(tmp_path, monkeypatch, capsys):
    """A changed numerical source recomputes; a changed CLI/figure module does not; the
    file records the hash of the code that computed it."""
    import shutil

    import continuum.io as cio

    root = tmp_path / "src"
    for pkg in ("continuum", "icidr"):
        shutil.copytree(Path(cio.__file__).resolve().parents[1] / pkg, root / pkg,
                        ignore=shutil.ignore_patterns("__pycache__"))
    h0 = cio.code_hash(root)
    assert h0 == cio.code_hash()  # the copy is the running code
    names = {p.name for p in cio.code_files(root)}
    assert {"solver.py", "model.py", "fd.py", "rheology.py", "initial.py"} <= names
    assert not names & {"cli.py", "figures.py", "io.py"}
    (root / "continuum/figures.py").write_text("# figures changed\n")
    assert cio.code_hash(root) == h0  # drawing code: no recompute
    for f in ("continuum/model.py", "icidr/initial.py"):
        p = root / f
        p.write_text(p.read_text() + "\n# changed\n")
        assert cio.code_hash(root) != h0, f
        h0 = cio.code_hash(root)
    case, path = small("continuum.integrator=scipy"), tmp_path / "p.nc"
    solve_cached(case, path, log=None)
    assert cio.stored_code(path) == cio.code_hash()
    assert solve_cached(case, path, log=print) is not None
    assert "already computed" in capsys.readouterr().out
    monkeypatch.setattr(cio, "code_hash", lambda root=None: "0123456789abcdef")  # new code
    solve_cached(case, path, log=print)
    out = capsys.readouterr().out
    assert "computed by other continuum code; recomputing" in out
    assert cio.stored_code(path) == "0123456789abcdef"


def test_both_code_caches_key_on_one_list_that_includes_the_forms(tmp_path):
    """The .nc cache and the numba cache key on the same hash; editing icidr/forms.py
    (where mu(I), Phi(I) live), a continuum numerics module or icidr/initial.py changes it,
    editing the figures does not."""
    import shutil

    from continuum import io, jit
    from continuum.sources import numerics_files, numerics_hash

    assert jit.cache_dir().name == io.code_hash() == numerics_hash()
    root = Path(io.__file__).resolve().parents[1]
    for part in ("continuum", "icidr"):
        shutil.copytree(root / part, tmp_path / part, ignore=shutil.ignore_patterns("__pycache__"))
    names = {p.relative_to(tmp_path).as_posix() for p in numerics_files(tmp_path)}
    assert {"icidr/forms.py", "icidr/initial.py", "continuum/model.py"} <= names
    before = numerics_hash(tmp_path)
    for f in ("icidr/forms.py", "continuum/grids/fd.py", "icidr/initial.py"):
        p = tmp_path / f
        p.write_text(p.read_text() + "\n# edited\n")
        assert numerics_hash(tmp_path) != before, f
        before = numerics_hash(tmp_path)
    (tmp_path / "continuum" / "figures.py").write_text("# edited\n")
    assert numerics_hash(tmp_path) == before
