"""Profiles of DEM runs and their ensemble statistics over repeats (app. C, fig. 8).

:class:`SlabProfiles` is an MDAnalysis analysis (``prepare / single frame / conclude`` of
``MDAnalysis.analysis.base.AnalysisBase``, results in ``.results``): it collects the
frames of a LAMMPS dump Universe and coarse-grains them in ONE vectorised call at the end.
:func:`repeat_profiles` coarse-grains one DEM repeat directory (frames of
:func:`repeat_frames`, times from its ``run.json``), and :class:`EnsembleProfiles` holds
the mean and standard deviation over repeats, per field, time and bin.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from MDAnalysis.analysis.base import AnalysisBase

from compare.coarse_grain import Profiles, bin_fields
from compare.dump_reader import STRESS_COLUMNS, _frame_of, open_dump, read_dump
from compare.frames import Frame, stack

FIELDS = ("phi", "u", "w", "p", "shear_stress", "mu")

class SlabProfiles(AnalysisBase):
    """Slab fields of every frame of a dump Universe (:func:`compare.dump_reader.open_dump`).

    ``SlabProfiles(u, bin_height=2, method="area", V0=1, dt=None, step0=0).run()`` ->
    ``.results.profiles`` (a :class:`compare.coarse_grain.Profiles`, ``t`` = (step - step0)
    dt, or the step when ``dt`` is None) and ``.results.steps``.
    """

    def __init__(self, universe, *, bin_height: float = 2.0, method: str = "area",
                 V0: float = 1.0, dt: float | None = None, step0: int = 0,
                 stress_bias: str = "deform", stress_columns=STRESS_COLUMNS, verbose=False):
        super().__init__(universe.trajectory, verbose=verbose)
        self._opts = dict(bin_height=bin_height, method=method)
        self._read = dict(stress_columns=stress_columns, V0=V0, stress_bias=stress_bias,
                          dt=dt, step0=step0)

    def _prepare(self):
        self._frames = []
        self._steps = []

    def _single_frame(self):
        self._frames.append(_frame_of(self._ts, **self._read))
        self._steps.append(int(self._ts.data["step"]))

    def _conclude(self):
        self.results.profiles = bin_fields(stack(self._frames), **self._opts)
        self.results.steps = np.array(self._steps)
        del self._frames


def dump_profiles(path, *, bin_height=2.0, method="area", V0=1.0, dt=None, step0=0):
    """Coarse-grain every frame of one dump file."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = SlabProfiles(open_dump(path), bin_height=bin_height, method=method, V0=V0, dt=dt,
                         step0=step0).run()
    return a.results.profiles


def repeat_frames(repeat_dir, stage: str = "transient") -> Frame:
    """All frames of ``<repeat_dir>/<stage>.dump`` (stacked); times from its run.json
    (contracts.md).

    transient: t = (step - transient_t0_step) dt, so t = 0 is the velocity replacement;
    steady: t since the start of the steady stage.
    """
    rdir = Path(repeat_dir)
    meta = json.loads((rdir / "run.json").read_text())
    dt = float(meta["dt"])
    if stage == "transient":
        step0 = int(meta["transient_t0_step"])
    else:
        step0 = int(meta.get("stage_end_steps", {}).get("prepare", 0))
    return read_dump(rdir / f"{stage}.dump", V0=1.0, dt=dt, step0=step0)


def repeat_profiles(repeat_dir, case, stage: str = "transient") -> Profiles:
    """Fields of ``<repeat_dir>/<stage>.dump`` (:func:`repeat_frames`), binned as the case
    says (``compare.bin_height``, ``compare.phi_method``)."""
    return bin_fields(repeat_frames(repeat_dir, stage), bin_height=case.compare.bin_height,
                      method=case.compare.phi_method)


@dataclass
class EnsembleProfiles:
    """Mean and standard deviation over repeats, per field: arrays ``(nt, nb)``.

    ``std`` is the sample standard deviation (ddof = 1) of the repeats -- the error bars of
    figure 8; ``n`` the number of repeats; ``samples`` the repeats themselves (n, nt, nb),
    for the statistical comparison (:mod:`compare.consistency`). ``w_max``: mean and std over repeats of the
    largest |w| over the bins at each time (figure 8d).
    """

    z: np.ndarray
    t: np.ndarray
    mean: dict = field(default_factory=dict)
    std: dict = field(default_factory=dict)
    n: int = 0
    w_max: tuple = ()
    bin_height: float = 2.0
    H: float = 0.0
    samples: dict = field(default_factory=dict)  # per field: the repeats (n, nt, nb)

    @classmethod
    def from_profiles(cls, runs: list[Profiles], fields=FIELDS) -> "EnsembleProfiles":
        if not runs:
            raise ValueError("EnsembleProfiles: no repeats")
        nt = min(len(r.t) for r in runs)
        t = runs[0].t[:nt]
        for r in runs:
            if not np.allclose(r.t[:nt], t, atol=1e-9) or not np.allclose(r.z, runs[0].z):
                raise ValueError("repeats have different output times or bins")
        mean, std, samples = {}, {}, {}
        for name in fields:
            a = np.stack([getattr(r, name)[:nt] for r in runs])
            samples[name] = a
            mean[name] = a.mean(axis=0)
            std[name] = a.std(axis=0, ddof=1) if len(runs) > 1 else np.zeros_like(mean[name])
        wm = np.stack([np.nanmax(np.abs(r.w[:nt]), axis=1) for r in runs])
        wstd = wm.std(axis=0, ddof=1) if len(runs) > 1 else np.zeros(nt)
        return cls(runs[0].z, t, mean, std, len(runs), (wm.mean(axis=0), wstd),
                   runs[0].bin_height, runs[0].H, samples)

    @property
    def edges(self) -> np.ndarray:
        return np.concatenate([self.z - self.bin_height / 2, [self.z[-1] + self.bin_height / 2]])
