"""Damaged DEM repeats in real runs: truncated, corrupted, unreadable, wrongly timed dumps are
reported by file and frame, counted as failed, never change the compared times of the
others, and ``--rerun-damaged`` reproduces the original bytes. Ctrl-C marks runs
interrupted and a rerun finishes them (slow)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from compare.cg.integrity import check_repeat
from icidr.case import load_case, packaged_case
from icidr.provenance import is_complete

from test_reliability import not_root, one_line

from conftest import SMALL, copy_run, validate  # noqa: E402  (the small validate run: conftest.py)

CASE = load_case(packaged_case("fig8_validate"), SMALL)
FRAME_LINES = 9 + 100  # header + atoms of one transient.dump frame


@pytest.fixture(scope="module")
def base(small_validate):
    return small_validate



def _times(out):
    return [line.split(",")[0] for line in (out / "errors.csv").read_text().splitlines()]


def test_truncated_repeat_is_reported_left_out_and_rerun_identically(base, tmp_path, capsys):
    d = copy_run(base, tmp_path)
    dump = d / "dem/repeat_001/transient.dump"
    original = dump.read_bytes()
    lines = original.decode().splitlines(True)
    dump.write_text("".join(lines[:3 * FRAME_LINES + 50])[:-7])  # mid-line, in frame 3
    capsys.readouterr()
    assert validate(d) == 3
    err = capsys.readouterr().err
    assert "repeat_001" in err and "--rerun-damaged" in err and "Traceback" not in err
    report = (d / "report.md").read_text()
    assert "repeat_001/transient.dump: frame 3 (t = 1.5): " in report
    assert "truncated: 41 of 100 atom lines (the file ends)" in report
    assert "no frame for t = 2.0001" in report
    s = json.loads((d / "summary.json").read_text())
    assert s["repeats_ok"] == 1 and s["repeats_failed"] == ["repeat_001"]
    assert _times(d) == _times(base)  # the other repeat keeps every compared time
    assert not is_complete(d)
    # on request the damaged stage runs again from the stored steady state: the same bytes
    assert validate(d, "--rerun-damaged") in (0, 1)
    assert dump.read_bytes() == original
    s = json.loads((d / "summary.json").read_text())
    assert s["repeats_ok"] == 2 and s["repeats_rerun"] == ["repeat_001"]
    assert (d / "errors.csv").read_bytes() == (base / "errors.csv").read_bytes()
    assert is_complete(d)


def test_corrupted_number_is_one_line_naming_file_frame_and_line(base, tmp_path, capsys):
    d = copy_run(base, tmp_path)
    dump = d / "dem/repeat_000/transient.dump"
    lines = dump.read_text().splitlines(True)
    k = FRAME_LINES + 9 + 4  # the 5th atom line of frame 1 (line k + 1 of the file)
    lines[k] = lines[k].replace(".", "x", 1)
    dump.write_text("".join(lines))
    capsys.readouterr()
    assert validate(d) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err and "ValueError" not in err
    assert "failed: 1 repeat(s) failed or damaged (repeat_000)" in err
    report = (d / "report.md").read_text()
    assert f"repeat_000/transient.dump: frame 1 (t = 0.5001): line {k + 1}: " in report
    assert "is not a number" in report


def test_wrong_times_missing_file_and_non_finite_values(base, tmp_path):
    d = copy_run(base, tmp_path)
    r0, r1 = d / "dem/repeat_000", d / "dem/repeat_001"
    text = (r0 / "transient.dump").read_text()
    lines = text.splitlines(True)
    step = int(lines[2 * FRAME_LINES + 1])
    lines[2 * FRAME_LINES + 1] = f"{step + 7}\n"  # frame 2 written at another step
    (r0 / "transient.dump").write_text("".join(lines))
    _, dmg = check_repeat(r0, CASE)
    msgs = [str(x) for x in dmg]
    assert any(m.startswith("repeat_000/transient.dump: frame 2 (t = ") and
               m.endswith(f"step {step + 7} is not an output step (frame at the wrong time)")
               for m in msgs), msgs
    assert any("no frame for t = 0.9999" in m for m in msgs), msgs
    lines = (r1 / "transient.dump").read_text().splitlines(True)
    cols = lines[FRAME_LINES + 9].split()
    cols[6] = "nan"
    lines[FRAME_LINES + 9] = " ".join(cols) + "\n"
    (r1 / "transient.dump").write_text("".join(lines))
    frames, dmg = check_repeat(r1, CASE)
    assert frames is None and [str(x) for x in dmg] == [
        "repeat_001/transient.dump: frame 1 (t = 0.5001): non-finite value (nan or inf)"]
    (r1 / "transient.dump").unlink()
    assert [str(x) for x in check_repeat(r1, CASE)[1]] == ["repeat_001/transient.dump: missing"]
    frames, dmg = check_repeat(base / "dem/repeat_000", CASE)
    assert dmg == [] and frames.n_frames == 5


def test_steady_inputs_of_the_fit_damaged_each_way_are_named(base, tmp_path):
    """icidr fit's inputs (series.csv, slabs_steady.dat) of a real finished repeat: intact,
    no damage; each way of damaging them gives one line naming the file (and the line)."""
    from compare.cg.integrity import steady_series_damage

    src = base / "dem" / "repeat_000"
    assert steady_series_damage(src, CASE) == []
    lines = (src / "series.csv").read_text().splitlines(keepends=True)
    n_steady = sum(",steady," in ln for ln in lines)
    cut = 1 + n_steady // 2                                   # rows kept: half the steady
    variants = {
        "truncated row": ("series.csv", "".join(lines[:-1]) + lines[-1][:9]),
        "nan": ("series.csv", "".join(lines[:3]) + "nan" + lines[3][lines[3].index(","):]
                + "".join(lines[4:])),
        "not a number": ("series.csv", "".join(lines[:2]) + "0.1x" +
                         lines[2][lines[2].index(","):] + "".join(lines[3:])),
        "short": ("series.csv", "".join(lines[:cut])),
        "slabs garbage": ("slabs_steady.dat", "# x\n1 2 3\nnot numbers here\n"),
        "slabs truncated": ("slabs_steady.dat", "".join(
            (src / "slabs_steady.dat").read_text().splitlines(keepends=True)[:-2])),
    }
    expect = {"truncated row": f"series.csv: line {len(lines)}: 2 of 13 columns",
              "not a number": "series.csv: not a table of numbers",
              "nan": "series.csv: line 4: t = nan is not finite",
              "short": "series.csv: steady rows end at t =",
              "slabs garbage": "slabs_steady.dat: complete blocks end at step None",
              "slabs truncated": "slabs_steady.dat: complete blocks end at step"}
    for what, (name, text) in variants.items():
        d = tmp_path / what.replace(" ", "_") / "repeat_000"
        shutil.copytree(src, d)
        (d / name).write_text(text)
        dmg = [str(x) for x in steady_series_damage(d, CASE)]
        assert len(dmg) == 1 and dmg[0].startswith("repeat_000/" + expect[what]), (what, dmg)
    (d / "slabs_steady.dat").unlink()
    assert [str(x) for x in steady_series_damage(d, CASE)] == [
        "repeat_000/slabs_steady.dat: missing"]


def test_unreadable_dump(base):
    top = Path(tempfile.mkdtemp(prefix="icidr-chmod-"))
    try:
        top.chmod(0o755)
        rdir = top / "repeat_000"
        shutil.copytree(base / "dem/repeat_000", rdir)
        (rdir / "transient.dump").chmod(0)
        with not_root():
            frames, dmg = check_repeat(rdir, CASE)
        assert frames is None
        assert [str(x) for x in dmg] == [
            "repeat_000/transient.dump: cannot be read: Permission denied"]
    finally:
        shutil.rmtree(top)


def _sigint_as_a_terminal_sends_it():
    """Popen's preexec_fn: SIGINT back to its default in the child, so that Python installs
    its KeyboardInterrupt handler, as under a terminal's Ctrl-C; a shell's background job
    (a CI runner's, say) starts its children with SIGINT ignored, which they would inherit."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _processes_in(d: Path) -> list[int]:
    """Pids of the processes whose working directory is ``d`` (LAMMPS runs in its repeat's)."""
    pids = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and Path(os.readlink(p / "cwd")) == d.resolve():
                pids.append(int(p.name))
        except OSError:
            continue
    return pids


@pytest.mark.slow
def test_ctrl_c_marks_the_run_interrupted_and_a_rerun_finishes_it(tmp_path):
    """SIGINT to the process group of a real `icidr validate` (as a terminal's Ctrl-C does)
    while LAMMPS runs: exit 130, the message, run.json 'interrupted', no LAMMPS left; the
    same command then finishes, with dumps identical to an uninterrupted run."""
    over = [s for s in SMALL if not s.startswith(("dem.steady_time", "dem.repeats"))]
    over += ["dem.steady_time=60.0", "dem.repeats=1"]  # ~200k steps: seconds of steady shear
    args = [sys.executable, "-m", "icidr.cli", "validate", "fig8_validate", "--quiet"]
    for s in over:
        args += ["--set", s]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = tmp_path / "v"
    p = subprocess.Popen(args + ["--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
                         preexec_fn=_sigint_as_a_terminal_sends_it)
    rdir = out / "dem/repeat_000"
    t0 = time.time()
    while time.time() - t0 < 120:  # until LAMMPS runs the steady stage
        if (rdir / "prepare.restart").exists() and _processes_in(rdir):
            break
        time.sleep(0.1)
    time.sleep(0.5)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert one_line(err) == "icidr validate: interrupted; rerun the same command to resume"
    meta = json.loads((out / "dem/repeat_000/run.json").read_text())
    assert meta["status"] == "interrupted" and meta["error"] is None
    assert not (out / "dem/repeat_000/steady.restart").exists()
    assert _processes_in(out / "dem/repeat_000") == []  # no LAMMPS left behind
    assert not is_complete(out)
    r = subprocess.run(args + ["--out", str(out)], capture_output=True, text=True, env=env)
    assert r.returncode in (0, 1), r.stderr
    assert json.loads((out / "dem/repeat_000/run.json").read_text())["status"] == "finished"
    assert is_complete(out)
    ref = tmp_path / "ref"
    r = subprocess.run(args + ["--out", str(ref)], capture_output=True, text=True, env=env)
    assert r.returncode in (0, 1), r.stderr
    for name in ("steady.dump", "transient.dump", "series.csv", "transient.restart"):
        assert ((out / "dem/repeat_000" / name).read_bytes()
                == (ref / "dem/repeat_000" / name).read_bytes()), name


def _gone_within(check, seconds: float) -> bool:
    t0 = time.time()
    while time.time() - t0 < seconds:
        if check():
            return True
        time.sleep(0.1)
    return False


def test_guard_takes_its_command_down_when_the_driver_is_killed(tmp_path):
    """A driver starts `sleep` under dem.guard (as it starts LAMMPS) and is SIGKILLed: no
    handler of the driver runs, yet the guard's process group is gone within 3 s; while the
    driver lives, the command runs and its exit code comes back (3 for `exit 3`)."""
    from dem import guard

    assert subprocess.run(guard.command(["sh", "-c", "exit 3"])).returncode == 3
    code = ("import subprocess, sys; sys.path.insert(0, sys.argv[1]); import guard; "
            "p = subprocess.Popen(guard.command(['sleep', '300']), start_new_session=True); "
            "print(p.pid, flush=True); p.wait()")
    d = subprocess.Popen([sys.executable, "-c", code, str(Path(guard.__file__).parent)],
                         stdout=subprocess.PIPE, text=True)
    group = int(d.stdout.readline())

    def sleeping():
        return any((Path("/proc") / p / "cmdline").read_bytes().startswith(b"sleep")
                   for p in os.listdir("/proc") if p.isdigit() and _in_group(int(p), group))

    assert _gone_within(sleeping, 5.0)                       # the command runs
    time.sleep(1.5)
    assert sleeping()                                        # and keeps running
    os.kill(d.pid, signal.SIGKILL)
    d.wait()

    def group_empty():
        try:
            os.killpg(group, 0)
        except ProcessLookupError:
            return True
        return False

    assert _gone_within(group_empty, 3.0 + guard.POLL_SECONDS)


def _in_group(pid: int, group: int) -> bool:
    try:
        return os.getpgid(pid) == group
    except OSError:
        return False


@pytest.mark.slow
def test_a_killed_driver_leaves_no_lammps_behind(tmp_path):
    from dem import guard

    """SIGKILL to a real `icidr dem` while LAMMPS runs a long steady stage (minutes): no
    handler runs, and yet no process is left in the repeat's directory within 5 s
    (dem.guard), where without the guard LAMMPS runs on as an orphan. The launcher is a
    plain exec, as a cluster's launcher may be."""
    over = [s for s in SMALL if not s.startswith(("dem.steady_time", "dem.repeats"))]
    over += ["dem.steady_time=3000.0", "dem.repeats=1"]
    launch = tmp_path / "exec_launcher"
    launch.write_text('#!/bin/sh\nshift 2\nexec "$@"\n')       # drops "-n 1"
    launch.chmod(0o755)
    args = [sys.executable, "-m", "icidr.cli", "dem", "fig8_validate", "--quiet",
            "--mpiexec", str(launch)]
    for s in over:
        args += ["--set", s]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = tmp_path / "d"
    p = subprocess.Popen(args + ["--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    rdir = out / "repeat_000"
    assert _gone_within(lambda: (rdir / "prepare.restart").exists()
                        and len(_processes_in(rdir)) >= 2, 120)   # guard + LAMMPS
    time.sleep(1.0)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    left = _gone_within(lambda: _processes_in(rdir) == [], 3.0 + 2 * guard.POLL_SECONDS)
    for pid in _processes_in(rdir):                 # (without the guard) clean up
        os.kill(pid, signal.SIGKILL)
    assert left, "LAMMPS outlived its driver"
