"""Where LAMMPS and MPI are: the ``lmp`` and ``mpiexec`` executables, and libmpi for in-process use.

The driver runs every deck as ``mpiexec -n K lmp -in in.deck`` in a subprocess, the same
command a cluster user types. By default both executables come from the environment of the
running Python (the PyPI ``lammps[mpi]`` wheel puts ``lmp`` and mpich's ``mpiexec`` in
``.venv/bin``). A user points to their own build with the environment variables
``ICIDR_LMP`` / ``ICIDR_MPIEXEC`` or the ``--lmp`` / ``--mpiexec`` options; ``ICIDR_LMP`` may
be a command with arguments (e.g. ``"lmp -sf omp"``).

For in-process use (small tests) :func:`lammps_module` preloads ``libmpi.so.12`` of the
``mpich`` wheel with ``RTLD_GLOBAL``; the wheel leaves it off the loader path, and
``lammps.lammps()`` fails with ``OSError: libmpi.so.12`` otherwise.
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import sys
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from icidr.case import CaseError


def _from_env_dir(name: str) -> str | None:
    p = Path(sys.executable).parent / name
    return str(p) if p.exists() else None


@dataclass(frozen=True)
class Launcher:
    """How to start LAMMPS on ``ranks`` MPI ranks: ``command(ranks) + ['-in', deck, ...]``."""

    lmp: tuple[str, ...]
    mpiexec: str | None

    def command(self, ranks: int) -> list[str]:
        if self.mpiexec is None:
            if ranks != 1:
                raise CaseError(f"dem.ranks = {ranks}: no mpiexec found; set ICIDR_MPIEXEC or "
                                "--mpiexec, or use dem.ranks = 1")
            return list(self.lmp)
        return [self.mpiexec, "-n", str(ranks), *self.lmp]

    def describe(self) -> str:
        return " ".join(self.command(1)).replace(" -n 1 ", " -n K ")


def launcher(lmp: str | None = None, mpiexec: str | None = None) -> Launcher:
    """The LAMMPS launcher: option > environment variable > this Python's env > ``PATH``."""
    lmp = lmp or os.environ.get("ICIDR_LMP") or _from_env_dir("lmp") or shutil.which("lmp")
    if not lmp:
        raise CaseError("no LAMMPS executable: install 'lammps[mpi]' or set ICIDR_LMP / --lmp "
                        "to an lmp built with the GRANULAR package")
    lmp_cmd = tuple(shlex.split(lmp))
    if shutil.which(lmp_cmd[0]) is None and not Path(lmp_cmd[0]).exists():
        raise CaseError(f"LAMMPS executable {lmp_cmd[0]!r} (ICIDR_LMP / --lmp) not found")
    mpi = (mpiexec or os.environ.get("ICIDR_MPIEXEC") or _from_env_dir("mpiexec")
           or shutil.which("mpiexec"))
    if mpi and shutil.which(mpi) is None and not Path(mpi).exists():
        raise CaseError(f"MPI launcher {mpi!r} (ICIDR_MPIEXEC / --mpiexec) not found")
    return Launcher(lmp_cmd, mpi or None)


@lru_cache(maxsize=1)
def load_libmpi() -> str | None:
    """Preload the mpich wheel's ``libmpi.so.12`` globally; return its path (None: not found)."""
    try:
        files = metadata.files("mpich") or []
    except metadata.PackageNotFoundError:
        return None
    for f in files:
        if f.name == "libmpi.so.12":  # libmpi.so is a linker script, not a library
            path = str(f.locate())
            ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            return path
    return None


def lammps_module():
    """The ``lammps`` Python module, importable in-process (libmpi preloaded)."""
    load_libmpi()
    import lammps

    return lammps


def new_lammps(log: str | None = None):
    """An in-process serial LAMMPS instance (quiet; ``log`` = path of its log or None)."""
    lm = lammps_module()
    args = ["-screen", "none", "-nocite", "-log", log or "none"]
    return lm.lammps(cmdargs=args)
