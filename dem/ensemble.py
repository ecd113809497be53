"""Ensembles of DEM repeats: seeds seed + k, run concurrently, resumable (app. C: 10 repeats).

``run_ensemble(case, out_dir)`` runs ``dem.repeats`` repeats in ``out_dir/repeat_000`` ...,
each as ``mpiexec -n dem.ranks lmp -in in.deck`` (:mod:`dem.lammps_env`), at most
``workers`` at a time (default: the usable cores // ranks). A repeat that fails is
reported (``RepeatResult.ok = False`` with the LAMMPS error) and the others go on. A stage
is finished when its restart file exists (LAMMPS writes ``<stage>.restart.part`` and renames
it as the stage's last act), so a rerun skips finished repeats and resumes an unfinished
one from the restart of its last finished stage (``-var start <stage>``); an interrupted
stage is rerun from its start, which reproduces what an uninterrupted run does.

Ctrl-C (or SIGTERM) stops the running LAMMPS processes (each runs in its own session, so
only the driver sees the terminal's Ctrl-C and stops them in order), marks those repeats
``"status": "interrupted"`` in their ``run.json`` and re-raises KeyboardInterrupt. The time
step is checked against the contact time (:func:`dem.contact.check_time_step`) before any
LAMMPS starts.

``dask=ADDRESS`` (or ``"local"``, or the environment variable ``ICIDR_DASK``) sends every
repeat as one task to a Dask cluster (:mod:`dem.dask_runner`); the task runs the same
:func:`run_repeat` on a worker, so reuse, failure isolation and the files are the same.

Per repeat: ``in.deck``, ``log.lammps``, ``*.restart``, ``steady.dump``, ``transient.dump``,
``series.csv`` (see :mod:`dem.outputs`), ``run.json`` (case TOML, seed, ranks, versions,
dt, ``transient_t0_step``, the (step, time) of every dump frame, the steadiness verdict of
:mod:`dem.steady`, status).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from icidr import locks
from icidr.case import CaseError
from icidr.provenance import versions, write_text_atomic
from dem import guard, identity, outputs, steady
from dem.contact import check_time_step
from dem.deck import STAGES, deck_text, schedule
from dem.lammps_env import Launcher, launcher as default_launcher
from dem.lees_edwards import shear_rate


@dataclass
class RepeatResult:
    index: int
    seed: int
    dir: Path
    ok: bool
    error: str | None = None
    status: str = ""  # finished | failed | interrupted | not started

    def __post_init__(self):
        if not self.status:
            self.status = "finished" if self.ok else "failed"


@dataclass
class EnsembleResult:
    out_dir: Path
    repeats: list[RepeatResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.repeats)

    @property
    def failed(self) -> list[RepeatResult]:
        return [r for r in self.repeats if not r.ok]


def repeat_dir(out_dir: Path, index: int) -> Path:
    return Path(out_dir) / f"repeat_{index:03d}"


def _normalise_stages(stages) -> tuple[str, ...]:
    if isinstance(stages, str):
        stages = [s.strip() for s in stages.split(",") if s.strip()]
    bad = [s for s in stages if s not in STAGES]
    if bad or not stages:
        raise CaseError(f"stages {tuple(stages)!r}: allowed are {', '.join(STAGES)}")
    return tuple(s for s in STAGES if s in stages)


def first_missing_stage(rdir: Path, stages: tuple[str, ...]) -> str | None:
    """The first requested stage without its restart file (None: the repeat is finished)."""
    for s in stages:
        if not (rdir / f"{s}.restart").exists():
            i = STAGES.index(s)
            if i > 0 and not (rdir / f"{STAGES[i - 1]}.restart").exists():
                raise CaseError(f"stage {s!r} of {rdir} needs {STAGES[i - 1]}.restart; run "
                                f"the {STAGES[i - 1]!r} stage first (--stages)")
            return s
    return None


class RunJsonDamaged(ValueError):
    """A repeat's run.json exists but is not a JSON object (cut, overwritten, not text):
    the repeat is damaged, its identity unknown; nothing of it is reused or rewritten."""


def _read_json(path: Path) -> dict:
    """run.json as a dict: {} when it does not exist, :class:`RunJsonDamaged` (naming the
    file and what is wrong) when it cannot be read or is not a JSON object."""
    name = f"{path.parent.name}/{path.name}"
    try:
        meta = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        return {}
    except OSError as e:
        raise RunJsonDamaged(f"{name}: cannot be read: {e.strerror or e}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RunJsonDamaged(f"{name}: not JSON ({e})") from None
    if not isinstance(meta, dict):
        raise RunJsonDamaged(f"{name}: not a JSON object ({type(meta).__name__})")
    return meta


def read_run_json(rdir) -> dict:
    """A repeat's run.json, strictly (:func:`_read_json`; {} if there is none)."""
    return _read_json(Path(rdir) / "run.json")


def _last_error(rdir: Path) -> str:
    for name in ("log.lammps", "lammps.out"):
        p = rdir / name
        if p.exists():
            lines = p.read_text(errors="replace").splitlines()
            err = [ln for ln in lines if "ERROR" in ln]
            if err:
                return err[-1].strip()
    p = rdir / "lammps.out"
    tail = p.read_text(errors="replace").strip().splitlines()[-3:] if p.exists() else []
    return " | ".join(tail) or "LAMMPS exited with an error (no message)"


def last_step(rdir: Path) -> int | None:
    """Timestep of the last thermo line of ``log.lammps`` (progress of a running repeat)."""
    p = rdir / "log.lammps"
    try:
        with open(p, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - 4096))
            text = f.read().decode(errors="replace")
    except FileNotFoundError:
        return None
    for line in reversed(text.splitlines()):
        tok = line.split()
        if len(tok) == 6:
            try:
                [float(x) for x in tok]
                return int(tok[0])
            except ValueError:
                continue
    return None


def _collect(case, rdir: Path, meta: dict) -> dict:
    """After LAMMPS: series.csv, dump frame lists, steadiness, series checks -> run.json."""
    sch = schedule(case)
    dt = sch.dt
    n = case.dem.n_particles
    rows = []
    for stage, t0 in (("steady", sch.prepare_end), ("transient", sch.transient_t0)):
        dat = rdir / f"series_{stage}.dat"
        if (rdir / f"{stage}.restart").exists() and dat.exists():
            rows += outputs.series_rows(outputs.read_series_dat(dat), stage=stage,
                                        t0_step=t0, dt=dt, n_atoms=n,
                                        shear_rate=shear_rate(case),
                                        density=case.dem.density)
    if rows:
        outputs.write_series_csv(rdir / "series.csv", rows)
    dumps = {}
    for stage, t0 in (("steady", sch.prepare_end), ("transient", sch.transient_t0)):
        p = rdir / f"{stage}.dump"
        if (rdir / f"{stage}.restart").exists() and p.exists():
            dumps[stage] = [[s, round((s - t0) * dt, 12)] for s in outputs.dump_steps(p)]
    meta["dumps"] = dumps
    problems = []
    st = [r for r in rows if r["stage"] == "steady"]
    if st:
        v = steady.judge([r["t"] for r in st], {q: [r[q] for r in st] for q in steady.QUANTITIES},
                         case.dem.steady_window)
        meta["steady"] = v.to_dict()
    # Frames are not parsed here: LAMMPS stops on a lost atom (``thermo_modify lost error``
    # in every stage of the deck), and a non-finite stress shows in the series. The frames
    # themselves are checked by compare (compare.smoke.check_chain).
    if any(not np.isfinite([r["pressure"], r["shear_stress"]]).all() for r in rows):
        problems.append("non-finite pressure or shear stress in the series")
    return {"problems": problems}


STAGE_FILES = {"prepare": ("prepare.restart",),
               "steady": ("steady.restart", "steady.dump", "series_steady.dat",
                          "slabs_steady.dat"),
               "transient": ("transient.restart", "transient.dump", "series_transient.dat",
                             "slabs_transient.dat")}


def discard_stage(rdir: Path, stage: str) -> None:
    """Remove the files of ``stage`` and of the stages after it (a damaged stage that is to
    be run again from the restart of the stage before it); run.json says so."""
    rdir = Path(rdir)
    locks.acquire(rdir.parent, locks.EXCLUSIVE)  # a reader of the ensemble now writes
    for s in STAGES[STAGES.index(stage):]:
        for name in STAGE_FILES[s]:
            (rdir / name).unlink(missing_ok=True)
    try:
        meta = _read_json(rdir / "run.json")
    except RunJsonDamaged:
        meta = {}
    if meta:
        meta.update({"status": "discarded", "error": f"{stage} stage discarded (damaged)"})
        write_text_atomic(rdir / "run.json", json.dumps(meta, indent=1, default=str))


def _reuse_or_refuse(rdir: Path, meta: dict, ids: dict, stages, *, dry: bool = False) -> None:
    """Keep the finished stages whose identity (:mod:`dem.identity`) is unchanged.

    A transient of another [initial] field or other output times is rerun from the same
    steady state (its files are replaced); a different preparation or steady state is
    refused with the keys that differ (never overwritten). ``dry``: only the refusal (a
    check before anything is touched: :func:`preflight`).
    """
    if not meta:
        return
    stored = meta.get("identity")
    if stored is None:
        raise CaseError(f"{rdir} holds a run of DEM deck protocol 1; this is protocol "
                        f"{identity.DECK_PROTOCOL} (the transient start and the series "
                        "changed): use another --out or remove it")
    for s in STAGES:
        if not (rdir / f"{s}.restart").exists() or stored.get(s) == ids[s]:
            continue
        diff = identity.differences(stored.get(s, {}), ids[s])
        if s == "transient" and stored.get("steady") == ids["steady"]:
            if "transient" in stages and not dry:
                _say(f"dem: {rdir.name}: new transient ({'; '.join(diff)}) from the same "
                     "steady state")
                for name in STAGE_FILES["transient"]:
                    (rdir / name).unlink(missing_ok=True)
                meta["status"] = "running"
            continue
        raise CaseError(f"{rdir} holds a {s} stage of another case ({'; '.join(diff)}); "
                        "use another --out or remove it")


def adopt_steady(rdir: Path, src: Path, ids: dict) -> bool:
    """Start the empty repeat ``rdir`` from the prepare and steady stages of ``src`` (the
    repeat with the same seed of another ensemble) if their identity is this case's; the
    files are copied, so the two ensembles share their steady states (their transients are
    then correlated with each other, each ensemble's repeats still independent)."""
    if (rdir / "steady.restart").exists() or (rdir / "run.json").exists():
        return False
    try:
        sm = _read_json(src / "run.json")
    except RunJsonDamaged:  # named by preflight(); this repeat runs its own steady state
        return False
    if not (src / "steady.restart").exists() or \
            sm.get("identity", {}).get("steady") != ids["steady"]:
        return False
    for name in STAGE_FILES["prepare"] + STAGE_FILES["steady"]:
        if (src / name).exists():
            shutil.copy2(src / name, rdir / name)
    meta = {"identity": {s: sm["identity"][s] for s in ("prepare", "steady")},
            "steady_from": str(src), "status": "running",
            "stage_ranks": {s: sm.get("stage_ranks", {}).get(s) for s in ("prepare", "steady")}}
    write_text_atomic(rdir / "run.json", json.dumps(meta, indent=1))
    return True


_say_lock = threading.Lock()


def _say(line: str) -> None:
    """One progress line to stderr, whole: repeats finish in several threads at once."""
    with _say_lock:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


def _run_lammps(cmd, rdir: Path, stop, procs, index, progress_info) -> int | None:
    """Run LAMMPS in ``rdir`` in its own session, under :mod:`dem.guard` (so it dies with
    this process, whatever launcher starts it); its exit code, or None if ``stop`` was set
    (then the whole process group was terminated)."""
    with open(rdir / "lammps.out", "w") as out:
        p = subprocess.Popen(guard.command(cmd), cwd=rdir, stdout=out,
                             stderr=subprocess.STDOUT,
                             env={**os.environ, "OMP_NUM_THREADS": "1"},
                             start_new_session=True)
        if procs is not None:
            procs[index] = (p, *progress_info)
        try:
            while True:
                try:
                    return p.wait(timeout=0.5)
                except subprocess.TimeoutExpired:
                    if stop is not None and stop.is_set():
                        _stop_process(p)
                        return None
        except BaseException:  # e.g. KeyboardInterrupt in a single-threaded caller
            _stop_process(p)
            raise


def _stop_process(p: subprocess.Popen) -> None:
    """SIGTERM to LAMMPS's process group (mpiexec and its ranks), SIGKILL after 10 s."""
    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(p.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            p.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _describe_run(meta: dict, case, ids: dict, stages, seed: int, index: int, ranks: int,
                  lau: Launcher, sch) -> None:
    """Fill ``meta`` (run.json) for this run: the identity of every stage run or kept, the
    case, seed, ranks, versions, the schedule's steps; status "running"."""
    stored = meta.get("identity", {})
    meta["identity"] = {s: (ids[s] if s in stages else stored.get(s, ids[s]))
                        for s in STAGES if s in stages or s in stored}
    meta.update({"case": case.to_toml(), "seed": seed, "index": index, "ranks": ranks,
                 "versions": versions(), "dt": sch.dt,
                 "transient_t0_step": sch.transient_t0,
                 "stage_end_steps": sch.stage_end, "n_particles": case.dem.n_particles,
                 "stages": list(stages), "launcher": lau.describe(),
                 "status": "running", "error": None})
    meta.setdefault("stage_ranks", {})


def _run_stages(case, rdir: Path, meta: dict, start: str, stages, sch, *, seed: int,
                index: int, ranks: int, lau: Launcher, stop, procs) -> bool:
    """Run the stages from ``start`` on in one LAMMPS process (``-var start <stage>``);
    False if ``stop`` stopped it, RuntimeError if LAMMPS failed or a stage is missing."""
    todo = stages[stages.index(start):]
    for s in todo:
        meta["stage_ranks"][s] = ranks
    write_text_atomic(rdir / "in.deck",
                      deck_text(case, seed=seed, ranks=ranks, stages=stages, repeat=index))
    write_text_atomic(rdir / "run.json", json.dumps(meta, indent=1))
    cmd = lau.command(ranks) + ["-in", "in.deck", "-var", "start", start,
                                "-log", "none", "-screen", "none", "-nocite"]
    t0 = time.time()
    rc = _run_lammps(cmd, rdir, stop, procs, index,
                     (rdir, sch.stage_start(start), sch.stage_end[todo[-1]]))
    meta.setdefault("wall_seconds", {})[",".join(todo)] = round(time.time() - t0, 3)
    if rc is None:  # stopped by Ctrl-C / SIGTERM: not a failure, a rerun resumes
        return False
    if rc != 0 or first_missing_stage(rdir, stages) is not None:
        raise RuntimeError(_last_error(rdir) + f" (exit code {rc})")
    return True


def _set_status(meta_path: Path, meta: dict, status: str, error: str | None = None) -> None:
    """run.json of a repeat that stopped: "interrupted" (a rerun resumes) or "failed"."""
    meta.update({"status": status, "error": error})
    write_text_atomic(meta_path, json.dumps(meta, indent=1, default=str))


def run_repeat(case, index: int, out_dir: Path, *, stages=STAGES, ranks: int | None = None,
               lau: Launcher | None = None, procs: dict | None = None,
               steady_from: Path | None = None, stop=None) -> RepeatResult:
    """Run (or resume, or skip) one repeat; never raises for a LAMMPS failure.

    ``steady_from``: an ensemble directory whose steady states to reuse (:func:`adopt_steady`);
    ``stop``: an object with ``is_set()`` (a ``threading.Event``, a Dask ``Event``); when it
    is set LAMMPS is stopped and the repeat is marked interrupted.
    """
    stages = _normalise_stages(stages)
    check_time_step(case)
    seed = case.dem.seed + index
    ranks = ranks or case.dem.ranks
    rdir = repeat_dir(out_dir, index)
    rdir.mkdir(parents=True, exist_ok=True)
    ids = identity.identities(case, seed)
    if steady_from is not None:
        adopt_steady(rdir, repeat_dir(steady_from, index), ids)
    meta_path = rdir / "run.json"
    try:
        meta = _read_json(meta_path)
    except RunJsonDamaged as e:  # never an "empty identity": nothing reused or rewritten
        return RepeatResult(index, seed, rdir, False, str(e), status="damaged")
    _reuse_or_refuse(rdir, meta, ids, stages)
    try:
        start = first_missing_stage(rdir, stages)
        if start is None and meta.get("status") == "finished":
            return RepeatResult(index, seed, rdir, True, None)
        lau = lau or default_launcher()
        sch = schedule(case)
        _describe_run(meta, case, ids, stages, seed, index, ranks, lau, sch)
        if start is not None and not _run_stages(case, rdir, meta, start, stages, sch,
                                                 seed=seed, index=index, ranks=ranks,
                                                 lau=lau, stop=stop, procs=procs):
            _set_status(meta_path, meta, "interrupted")
            return RepeatResult(index, seed, rdir, False, "interrupted", status="interrupted")
        checks = _collect(case, rdir, meta)
        if checks["problems"]:
            raise RuntimeError("; ".join(checks["problems"]))
        meta["status"] = "finished"
        write_text_atomic(meta_path, json.dumps(meta, indent=1))
        return RepeatResult(index, seed, rdir, True, None)
    except CaseError:
        raise
    except KeyboardInterrupt:  # called from the main thread itself: LAMMPS was stopped
        _set_status(meta_path, meta, "interrupted")
        raise
    except Exception as e:  # a failed repeat is reported, the others go on
        _set_status(meta_path, meta, "failed", str(e))
        return RepeatResult(index, seed, rdir, False, str(e))
    finally:
        if procs is not None:
            procs.pop(index, None)


def default_workers(ranks: int) -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, cores // max(1, ranks))


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class _Progress(threading.Thread):
    """Prints simulated time, steps/s and ETA of the running repeats every few seconds."""

    def __init__(self, case, procs: dict, total_steps: int, n: int, done: list, every=5.0):
        super().__init__(daemon=True)
        self.case, self.procs, self.total, self.n, self.done = case, procs, total_steps, n, done
        self.every, self.stop = every, threading.Event()
        self.t_start = time.time()
        self.finished_steps = 0

    def run(self):
        dt = self.case.dem.dt
        while not self.stop.wait(self.every):
            running = list(self.procs.values())
            cur = []
            for _, rdir, s0, s1 in running:
                s = last_step(rdir)
                cur.append(max(0, min(s1, s or s0) - s0))
            done_steps = self.finished_steps + sum(cur)
            el = time.time() - self.t_start
            rate = done_steps / el if el > 0 else 0.0
            eta = (self.total - done_steps) / rate if rate > 0 else float("nan")
            sims = " ".join(f"{r[1].name}:t={(r[2] + c) * dt:.1f}" for r, c in zip(running, cur))
            _say(f"dem: {len(self.done)}/{self.n} repeats done | {sims} | "
                 f"{rate:,.0f} steps/s | ETA {_fmt_s(eta) if eta == eta else '?'}")

    def repeat_done(self, r: RepeatResult, steps: int) -> None:
        """Count a finished (or failed) repeat's ``steps`` and say how it ended."""
        self.finished_steps += steps
        msg = "ok" if r.ok else f"FAILED: {r.error}"
        _say(f"dem: {r.dir.name} (seed {r.seed}) {msg}")


def dask_address(dask: str | None = None) -> str | None:
    """The Dask scheduler to use: ``dask``, else $ICIDR_DASK, else None (local threads)."""
    a = dask if dask is not None else os.environ.get("ICIDR_DASK", "")
    return a.strip() or None


def _steps_to_run(case, out_dir: Path, ks, stages, steady_from) -> dict:
    """LAMMPS steps each repeat ``k`` still has to run, once ``steady_from``'s steady states
    are adopted (:func:`adopt_steady`); 0 for a finished repeat."""
    sch = schedule(case)
    steps_of = {}
    for k in ks:
        if steady_from is not None:
            repeat_dir(out_dir, k).mkdir(parents=True, exist_ok=True)
            adopt_steady(repeat_dir(out_dir, k), repeat_dir(steady_from, k),
                         identity.identities(case, case.dem.seed + k))
        start = first_missing_stage(repeat_dir(out_dir, k), stages)
        steps_of[k] = 0 if start is None else sch.stage_end[stages[-1]] - sch.stage_start(start)
    return steps_of


def _warn_unsteady(results) -> None:
    """A warning per finished repeat whose steady stage failed the plateau test (dem.steady)."""
    for r in results:
        try:
            v = _read_json(r.dir / "run.json").get("steady")
        except RunJsonDamaged:
            continue
        if r.ok and v and not v.get("steady", True):
            _say(f"dem: warning: {r.dir.name} not steady by the plateau test "
                 f"({v.get('reason')}); consider a longer dem.steady_time")


def _steady_source_problems(case, steady_from, ks) -> list[str]:
    """CaseError if ``steady_from`` is not an ensemble directory whose steady states this
    case can start from (missing, a file, empty, or every repeat of another case); the
    lines of its repeats that cannot be adopted otherwise (those run their own)."""
    opt = f"--steady-from {str(steady_from)!r}"
    src = Path(steady_from)
    if not src.exists():
        raise CaseError(f"{opt}: no such directory")
    if not src.is_dir():
        raise CaseError(f"{opt}: is a file; expected an ensemble directory (e.g. an icidr "
                        "fit's phi0_<phi0>/ or a validate run's dem/)")
    if not any(src.glob("repeat_*/steady.restart")):
        raise CaseError(f"{opt}: holds no finished steady state (repeat_NNN/steady.restart)")
    bad, good = [], 0
    for k in ks:
        rs = repeat_dir(src, k)
        if not (rs / "steady.restart").exists():
            bad.append(f"{rs.name}: no steady.restart")
            continue
        try:
            stored = _read_json(rs / "run.json").get("identity", {}).get("steady")
        except RunJsonDamaged as e:
            bad.append(str(e))
            continue
        want = identity.identities(case, case.dem.seed + k)["steady"]
        if stored != want:
            bad.append(f"{rs.name}: a steady state of another case "
                       f"({'; '.join(identity.differences(stored or {}, want))})")
        else:
            good += 1
    if not good:
        raise CaseError(f"{opt}: none of its steady states is this case's ({bad[0]})")
    return bad


def preflight(case, out_dir, *, stages=STAGES, repeats: int | None = None, workers=None,
              steady_from=None, indices=None, dask: str | None = None) -> str:
    """Everything that would refuse this ensemble, checked before anything is touched
    (exit 2 leaves a finished result as it was): the stages, the time step, the size
    (:mod:`dem.resources`), ``steady_from`` and the identity of every stored repeat
    (another case's preparation or steady state is refused). A damaged run.json is not
    refused here: that repeat is reported damaged. -> the size estimate (one line)."""
    from dem import resources

    stages = _normalise_stages(stages)
    check_time_step(case)
    schedule(case)
    n = repeats or case.dem.repeats
    m = n if indices is None else len(indices)
    size = resources.check(case, out_dir, m, workers or min(m or 1,  # before a list of a
                           default_workers(case.dem.ranks)), dask=dask_address(dask))  # 1e9
    ks = list(range(n)) if indices is None else sorted(indices)
    if dask_address(dask):
        from dem.dask_runner import check_scheduler

        check_scheduler(dask_address(dask))
    if steady_from is not None:
        for line in _steady_source_problems(case, steady_from, ks):
            _say(f"dem: --steady-from: {line}; that repeat runs its own steady state")
    for k in ks:
        rdir = repeat_dir(out_dir, k)
        try:
            meta = _read_json(rdir / "run.json")
        except RunJsonDamaged:
            continue
        _reuse_or_refuse(rdir, meta, identity.identities(case, case.dem.seed + k), stages,
                         dry=True)
    return size


def _only_reads(case, out_dir, ks, stages) -> bool:
    """Every repeat ``ks`` finished with this case's stages: nothing to run or change."""
    for k in ks:
        rdir = repeat_dir(out_dir, k)
        try:
            meta = _read_json(rdir / "run.json")
        except RunJsonDamaged:
            continue  # reported damaged, never written
        ids = identity.identities(case, case.dem.seed + k)
        if meta.get("status") != "finished" or any(
                not (rdir / f"{s}.restart").exists() or
                meta.get("identity", {}).get(s) != ids[s] for s in stages):
            return False
    return True


def run_ensemble(case, out_dir, *, stages=STAGES, workers=None, progress=True,
                 ranks: int | None = None, lmp: str | None = None,
                 mpiexec: str | None = None, repeats: int | None = None,
                 steady_from=None, indices=None, dask: str | None = None) -> EnsembleResult:
    """Run the ensemble of ``dem.repeats`` repeats (read by compare.ensemble).

    ``steady_from``: an ensemble directory whose steady states the repeats start from;
    ``indices``: run only these repeats (e.g. damaged ones); ``dask``: see the module.
    """
    with locks.scope():
        return _run_ensemble(case, out_dir, stages=stages, workers=workers,
                             progress=progress, ranks=ranks, lmp=lmp, mpiexec=mpiexec,
                             repeats=repeats, steady_from=steady_from, indices=indices,
                             dask=dask)


def _run_ensemble(case, out_dir, *, stages, workers, progress, ranks, lmp, mpiexec,
                  repeats, steady_from, indices, dask) -> EnsembleResult:
    stages = _normalise_stages(stages)
    out_dir = Path(out_dir)
    size = preflight(case, out_dir, stages=stages, repeats=repeats, workers=workers,
                     steady_from=steady_from, indices=indices, dask=dask)  # before LAMMPS
    ranks = ranks or case.dem.ranks
    n = repeats or case.dem.repeats
    ks = list(range(n)) if indices is None else sorted(indices)
    address = dask_address(dask)
    # one writer or several readers (icidr.locks): a stored, finished ensemble is only read
    reads = steady_from is None and _only_reads(case, out_dir, ks, stages)
    locks.acquire(out_dir, locks.SHARED if reads else locks.EXCLUSIVE)
    if steady_from is not None:
        locks.acquire(steady_from, locks.SHARED)
    lau = None if address else default_launcher(lmp, mpiexec)
    workers = workers or min(len(ks) or 1, default_workers(ranks))
    steps_of = _steps_to_run(case, out_dir, ks, stages, steady_from)
    procs: dict = {}
    done: list = []
    todo_steps = sum(steps_of.values())
    mon = _Progress(case, procs, todo_steps, len(ks), done) if progress else None
    if mon:
        if address:  # the memory is the workers': say that it was not checked
            print(f"dem: {size}")
        where = f"on Dask ({address})" if address else f"{workers} at a time"
        print(f"dem: {len(ks)} repeats x {ranks} rank(s), {where}, {todo_steps:,} steps "
              f"to run -> {out_dir}")
        mon.start()

    def report(r):
        done.append(r)
        if mon:
            mon.repeat_done(r, steps_of[r.index])

    try:
        if address:
            results = _run_dask(address, case, out_dir, ks, stages, ranks, lmp, mpiexec,
                                workers, procs, report)
        else:
            results = _run_threads(case, out_dir, ks, stages, ranks, lau, workers, procs,
                                   report, steady_from)
    finally:
        if mon:
            mon.stop.set()
    if progress:
        _warn_unsteady(results)
    return EnsembleResult(out_dir, results)


def _run_dask(address, case, out_dir, ks, stages, ranks, lmp, mpiexec, workers, procs,
              report):
    """The repeats ``ks`` as tasks on the Dask cluster at ``address`` (dem.dask_runner)."""
    from dem.dask_runner import run_on_dask

    sch = schedule(case)
    return run_on_dask(address, case, out_dir, ks, stages=stages, ranks=ranks, lmp=lmp,
                       mpiexec=mpiexec, workers=workers, procs=procs,
                       steps=(sch.stage_start, sch.stage_end, stages), on_done=report)


def _run_threads(case, out_dir, ks, stages, ranks, lau, workers, procs, report,
                 steady_from=None):
    """Repeats as local LAMMPS processes, ``workers`` at a time; Ctrl-C stops them all,
    marks them interrupted and re-raises."""
    stop = threading.Event()

    def one(k):
        if stop.is_set():
            return None
        r = run_repeat(case, k, out_dir, stages=stages, ranks=ranks, lau=lau, procs=procs,
                       steady_from=steady_from, stop=stop)
        if not stop.is_set():
            report(r)
        return r

    ex = ThreadPoolExecutor(max_workers=workers)
    futures = []
    try:
        futures = [ex.submit(one, k) for k in ks]
        return [f.result() for f in futures]
    except BaseException:  # Ctrl-C etc.: stop the running LAMMPS; a rerun resumes
        stop.set()
        for f in futures:
            f.cancel()
        raise
    finally:
        ex.shutdown(wait=True)  # the running repeats stop LAMMPS within 0.5 s
