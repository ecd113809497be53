"""The DEM half of ``icidr smoke`` (the command is in ``compare/cli.py``): the run and its series.

A 250-disk cell (H = 10) is prepared, sheared for 50 time units (frames in the last 40) and
given the case's sine field (5.7) for one time unit, on 2 MPI ranks
(:func:`run_smoke_ensemble`). LAMMPS stops the repeat on a lost atom
(``thermo_modify lost error``). :func:`series_problems` checks what dem itself wrote in
``series.csv``: finite pressure, shear stress and kinetic energy, mean steady shear stress
> 0. The checks on the frames (all atoms, finite per-atom stress, linear steady mean u
profile, the [initial] field in the first transient frame) use compare's reader and
coarse-graining: :func:`compare.jobs.chain_check.check_chain`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from icidr.case import load_case, packaged_case
from dem import outputs

SMOKE_OVERRIDES = {
    "dem.n_particles": 250, "cell.H": 10.0, "dem.steady_time": 50.0,
    "dem.steady_window": 40.0, "dem.steady_dump_interval": 0.5, "dem.prepare_time": 3.0,
    "continuum.t_end": 1.0, "continuum.output_times": [0.0, 0.5, 1.0],
    "dem.repeats": 1, "dem.ranks": 2,
}


def smoke_case(overrides=()):
    case = load_case(packaged_case("fig8_validate"), SMOKE_OVERRIDES)
    return case.replace(dict(overrides)) if overrides else case


def run_smoke_ensemble(out_dir: str | Path, overrides=()):
    """Run (or reuse) the smoke case's single repeat in ``out_dir`` -> (case, RepeatResult)."""
    from dem.ensemble import run_ensemble

    case = smoke_case(overrides)
    res = run_ensemble(case, Path(out_dir), progress=False)
    return case, res.repeats[0]


def series_problems(rdir: Path) -> list[str]:
    """Problems in the ``series.csv`` of one finished repeat (empty list: all good)."""
    problems = []
    ser = outputs.read_series_csv(Path(rdir) / "series.csv")
    for k in ("pressure", "shear_stress", "kinetic_energy"):
        if not np.isfinite(ser[k]).all():
            problems.append(f"series.csv: non-finite {k}")
    st = ser["stage"] == "steady"
    tau = float(np.mean(ser["shear_stress"][st]))
    if not tau > 0:
        problems.append(f"mean steady shear stress {tau:.3g} is not > 0")
    return problems
