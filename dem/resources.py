"""What an ensemble needs of this machine: disk for its files, memory for LAMMPS and for
reading a dump back, estimated from the case before any run (a billion disks or a hundred
million repeats are refused at once, with the estimate, instead of filling the machine).

Disk per repeat: the dump frames the schedule writes (:func:`dem.stages.schedule`: steady
window and transient output times) at :data:`DUMP_BYTES_PER_ATOM` per atom line, three
restarts at :data:`RESTART_BYTES_PER_ATOM`, and :data:`REPEAT_BYTES` of logs and series.
Memory: :data:`LAMMPS_BYTES_PER_ATOM` per atom of each repeat running at once (``workers``)
plus reading one transient dump back (:data:`READ_FACTOR` times its size: the text, its
lines and the arrays; :mod:`compare.cg.integrity`). The constants are upper bounds measured on
the packaged cases (a 100-disk repeat writes 134 bytes per atom line and 140-210 bytes per
atom per restart).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from icidr.case import CaseError
from dem import stages as stage_table
from dem.stages import schedule

DUMP_BYTES_PER_ATOM = 140
RESTART_BYTES_PER_ATOM = 250
REPEAT_BYTES = 200_000
LAMMPS_BYTES_PER_ATOM = 2_000
LAMMPS_BYTES = 60_000_000  # a LAMMPS process with no atoms
READ_FACTOR = 6


def _fmt(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def available_memory() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where it cannot be read)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def estimate(case, repeats: int, workers: int) -> dict:
    """Bytes of disk for ``repeats`` repeats and of memory with ``workers`` at once."""
    sch = schedule(case)
    n = case.dem.n_particles
    frames = sum(len(sch.frames(s)) for s in stage_table.names())
    dump = DUMP_BYTES_PER_ATOM * n
    per_repeat = (dump * frames + len(stage_table.names()) * RESTART_BYTES_PER_ATOM * n
                  + REPEAT_BYTES)
    memory = (min(workers, repeats) * (LAMMPS_BYTES + LAMMPS_BYTES_PER_ATOM * n)
              + READ_FACTOR * dump * len(sch.transient_frames))
    return {"disk": per_repeat * repeats, "disk_per_repeat": per_repeat, "memory": memory}


def check(case, out_dir, repeats: int, workers: int, *, dask: str | None = None) -> str:
    """CaseError (exit 2) naming ``dem.n_particles`` / ``dem.repeats`` and the estimate when
    the ensemble cannot fit this machine's free disk (at ``out_dir``) or memory; with
    ``dask`` the memory is the workers' and is not checked here (said in the returned
    line). -> one line describing what was checked."""
    est = estimate(case, repeats, workers)
    d = Path(out_dir)
    while not d.exists() and d != d.parent:
        d = d.parent
    try:
        free = shutil.disk_usage(d).free
    except OSError:
        free = None
    mem = None if dask else available_memory()
    what = (f"dem.n_particles = {case.dem.n_particles}, dem.repeats = {repeats}: needs about "
            f"{_fmt(est['disk'])} of disk ({_fmt(est['disk_per_repeat'])} per repeat)")
    if free is not None and est["disk"] > free:
        raise CaseError(f"{what}; {_fmt(free)} free at {d}: allowed is what fits")
    if mem is not None and est["memory"] > mem:
        raise CaseError(f"dem.n_particles = {case.dem.n_particles}: needs about "
                        f"{_fmt(est['memory'])} of memory with {min(workers, repeats)} "
                        f"repeat(s) at once; {_fmt(mem)} available: allowed is what fits "
                        "(fewer --workers, or a cluster: --dask)")
    return what + (f" and {_fmt(est['memory'])} of memory" if mem is not None else
                   "; memory not checked (Dask workers)")


__all__ = ["estimate", "check", "available_memory"]
