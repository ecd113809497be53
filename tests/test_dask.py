"""DEM repeats on a Dask cluster (a LocalCluster of 2 worker processes): every file a repeat
writes is byte-identical to a local run; reuse and failure isolation are the same."""

import json

import pytest

distributed = pytest.importorskip("distributed")  # the optional extra icidr[dask]

from dem import run_ensemble  # noqa: E402
from dem.smoke import smoke_case  # noqa: E402
from icidr.cli import main as icidr_main  # noqa: E402
from conftest import TINY_DEM, as_sets  # noqa: E402

CASE = smoke_case({**TINY_DEM, "dem.repeats": 2, "continuum.t_end": 1.0,
                   "continuum.output_times": [0.0, 0.5, 1.0]})
FILES = ("prepare.restart", "steady.restart", "transient.restart", "steady.dump",
         "transient.dump", "series.csv", "series_steady.dat", "series_transient.dat",
         "slabs_steady.dat", "slabs_transient.dat", "in.deck")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


@pytest.mark.slow
def test_dask_repeats_are_byte_identical_reused_and_isolated(tmp_path, cluster):
    local = run_ensemble(CASE, tmp_path / "local", progress=False, workers=2)
    dask = run_ensemble(CASE, tmp_path / "dask", progress=False, dask=cluster.scheduler_address)
    assert local.ok and dask.ok, [r.error for r in dask.repeats]
    for k in range(2):
        a, b = tmp_path / "local" / f"repeat_{k:03d}", tmp_path / "dask" / f"repeat_{k:03d}"
        for name in FILES:
            assert (a / name).read_bytes() == (b / name).read_bytes(), (k, name)
        meta = json.loads((b / "run.json").read_text())
        assert meta["status"] == "finished" and meta["seed"] == CASE.dem.seed + k
    # reuse: a second submission launches no LAMMPS (files untouched)
    r0, r1 = (tmp_path / "dask" / f"repeat_{k:03d}" for k in range(2))
    mtimes = {p: p.stat().st_mtime_ns for p in r0.iterdir()}
    again = run_ensemble(CASE, tmp_path / "dask", progress=False,
                         dask=cluster.scheduler_address)
    assert again.ok and {p: p.stat().st_mtime_ns for p in r0.iterdir()} == mtimes
    # failure isolation: a broken restart fails its repeat only, with the LAMMPS error
    for name in ("transient.restart", "transient.dump"):
        (r1 / name).unlink()
    (r1 / "steady.restart").write_bytes(b"not a restart file")
    res = run_ensemble(CASE, tmp_path / "dask", progress=False,
                       dask=cluster.scheduler_address)
    assert [r.ok for r in res.repeats] == [True, False]
    assert "ERROR" in res.repeats[1].error
    assert json.loads((r1 / "run.json").read_text())["status"] == "failed"


@pytest.mark.slow
def test_dask_local_from_the_command_line(tmp_path, monkeypatch, capsys):
    """`--dask local` starts (and closes) a LocalCluster; ICIDR_DASK does the same."""
    args = ["dem", "fig8_validate", "--out", str(tmp_path), "--quiet", "--workers", "2",
            "--stages", "prepare"]
    for s in as_sets({**TINY_DEM, "dem.repeats": 2}):
        args += ["--set", s]
    monkeypatch.delenv("ICIDR_DASK", raising=False)
    assert icidr_main(args + ["--dask", "local"]) == 0
    assert "2/2 repeats finished" in capsys.readouterr().out
    assert all((tmp_path / f"repeat_{k:03d}/prepare.restart").exists() for k in range(2))
    monkeypatch.setenv("ICIDR_DASK", "tcp://127.0.0.1:1")  # nothing listens there
    monkeypatch.setenv("ICIDR_DASK_TIMEOUT", "2")
    assert icidr_main(args) == 2
    err = capsys.readouterr().err
    assert "cannot connect to a Dask scheduler" in err and "ICIDR_DASK" in err


@pytest.mark.slow
def test_ctrl_c_on_a_local_dask_cluster_marks_the_repeats_interrupted(tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C) of `icidr dem --dask local`: the
    workers do not die mid-task, their LAMMPS stop, both repeats are 'interrupted'."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from test_damaged_repeats import _processes_in, _sigint_as_a_terminal_sends_it
    from test_reliability import one_line

    args = [sys.executable, "-m", "icidr.cli", "dem", "fig8_validate", "--out", str(tmp_path),
            "--quiet", "--dask", "local", "--workers", "2"]
    for s in as_sets({**TINY_DEM, "dem.repeats": 2, "dem.steady_time": 60.0,
                      "continuum.t_end": 1.0, "continuum.output_times": [0.0, 1.0]}):
        args += ["--set", s]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"}, start_new_session=True,
                         preexec_fn=_sigint_as_a_terminal_sends_it)
    dirs = [tmp_path / f"repeat_{k:03d}" for k in range(2)]
    t0 = time.time()
    while time.time() - t0 < 120:  # both repeats in their steady stage
        if all((d / "prepare.restart").exists() and _processes_in(d) for d in dirs):
            break
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130
    assert one_line(err) == "icidr dem: interrupted; rerun the same command to resume"
    for d in dirs:
        assert json.loads((d / "run.json").read_text())["status"] == "interrupted"
        assert not (d / "steady.restart").exists() and _processes_in(d) == []
