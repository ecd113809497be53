"""Reading what a DEM repeat wrote: ``dump custom`` frames and the per-stage series files.

Dump columns (contracts.md): ``id type radius mass x y vx vy omegaz c_stress[1]
c_stress[2] c_stress[4]``; per-atom stress is stress x area with the sign of -virial, its
kinetic part about u = V0 y/H. Positions are as LAMMPS holds them: an atom not yet remapped
(LAMMPS remaps at neighbour-list rebuilds) can lie a little outside [0, H); wrap it with the
Lees–Edwards velocity shift (:func:`dem.lees_edwards.wrap_y`). ``series.csv`` (written by :func:`write_series_csv`) has one
row per averaging interval of the shearing stages:

* ``t``: time within the stage (steady: since u = z/H was imposed; transient: since the
  velocity replacement), ``stage``, ``step``;
* ``pressure`` = (Pxx + Pyy)/2 and ``shear_stress`` = -Pxy (tau_xz of the paper, > 0 when
  u_z > 0), kinetic parts about the streaming profile;
* ``kinetic_energy`` = sum m |v - u_stream|^2 / 2 (the granular temperature times the
  2N - 2 degrees of freedom over 2), ``ke_total`` (translational, total velocities),
  ``ke_rot`` (sum I omega^2/2, I = m r^2/2); ``mu`` = shear_stress/pressure and
  ``I`` = (V0/H) d/sqrt(pressure/rho_*) (1.1) with d = rho_* = 1.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from icidr.provenance import write_text_atomic

SERIES_COLUMNS = ("t", "pressure", "shear_stress", "kinetic_energy", "stage", "step",
                  "ke_total", "ke_rot", "mu", "I")


@dataclass(frozen=True)
class DumpFrame:
    """One ``dump custom`` frame: timestep, box (xlo, xhi, ylo, yhi, xy) and named columns."""

    step: int
    box: tuple[float, float, float, float, float]
    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def n_atoms(self) -> int:
        return len(next(iter(self.columns.values())))


def read_dump(path: str | Path) -> list[DumpFrame]:
    """All frames of a LAMMPS ``dump custom`` text file (triclinic or orthogonal box)."""
    frames = []
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines) and lines[i].startswith("ITEM: TIMESTEP"):
        step = int(lines[i + 1])
        n = int(lines[i + 3])
        head = lines[i + 4]
        b = [list(map(float, lines[i + 5 + k].split())) for k in range(3)]
        xy = b[0][2] if "xy" in head else 0.0
        if "xy" in head:  # bounding box -> box bounds (LAMMPS Howto triclinic)
            xlo = b[0][0] - min(0.0, xy)
            xhi = b[0][1] - max(0.0, xy)
        else:
            xlo, xhi = b[0][0], b[0][1]
        names = lines[i + 8].split()[2:]
        data = np.loadtxt(io.StringIO("\n".join(lines[i + 9:i + 9 + n])), ndmin=2)
        cols = {name: data[:, k] for k, name in enumerate(names)}
        if "id" in cols:
            cols["id"] = cols["id"].astype(int)
        if "type" in cols:
            cols["type"] = cols["type"].astype(int)
        frames.append(DumpFrame(step, (xlo, xhi, b[1][0], b[1][1], xy), cols))
        i += 9 + n
    return frames


def dump_steps(path: str | Path) -> list[int]:
    """Timesteps of the frames of a dump file, without parsing the atoms."""
    steps, grab = [], False
    with open(path) as f:
        for line in f:
            if grab:
                steps.append(int(line))
                grab = False
            elif line.startswith("ITEM: TIMESTEP"):
                grab = True
    return steps


def read_series_dat(path: str | Path) -> np.ndarray:
    """Rows (step, press, pxy, T_deform, ke_total, ke_rot) of a ``series_<stage>.dat``."""
    return np.loadtxt(path, comments="#", ndmin=2)


def series_rows(dat: np.ndarray, *, stage: str, t0_step: int, dt: float, n_atoms: int,
                shear_rate: float, density: float) -> list[dict]:
    rows = []
    for step, p, pxy, T, ke, ker in dat:
        tau = -pxy
        rows.append({"t": (step - t0_step) * dt, "pressure": p, "shear_stress": tau,
                     "kinetic_energy": T * (2 * n_atoms - 2) / 2, "stage": stage,
                     "step": int(step), "ke_total": ke, "ke_rot": ker,
                     "mu": tau / p if p > 0 else float("nan"),
                     "I": shear_rate / np.sqrt(p / density) if p > 0 else float("nan")})
    return rows


def write_series_csv(path: str | Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SERIES_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in r.items()})
    write_text_atomic(path, buf.getvalue())


def read_series_csv(path: str | Path) -> dict[str, np.ndarray]:
    """series.csv as columns (``stage`` as a string array)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    out = {}
    for k in SERIES_COLUMNS:
        vals = [r[k] for r in rows]
        out[k] = np.array(vals) if k == "stage" else np.array(vals, dtype=float)
    return out
