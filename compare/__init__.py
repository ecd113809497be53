"""Comparison layer: coarse-graining of DEM frames, DEM vs continuum errors, mu(I)/Phi(I) fit.

Modules: :mod:`compare.frames` (particle arrays), :mod:`compare.coarse_grain` (slab fields,
app. C and (C 1)), :mod:`compare.kernel` (Gaussian/Lucy kernels), :mod:`compare.dump_reader`
(LAMMPS dumps via MDAnalysis), :mod:`compare.ensemble` (per-repeat profiles, mean/std),
:mod:`compare.errors` (the error metric), :mod:`compare.fit` ((2.10), (2.11) fits),
:mod:`compare.table1` (``icidr fit``), :mod:`compare.validate` (``icidr validate``),
:mod:`compare.paper` (``icidr paper``), :mod:`compare.smoke` (``icidr smoke``, ``check_chain``).

Public Python API (README, "Python API"; changed only with a deprecation):
``compare.validate.validate`` (the whole ``icidr validate`` job), :func:`checked_ensemble` (the intact
repeats of an ensemble coarse-grained, damaged ones reported), :func:`check_repeat`,
:func:`repeat_profiles`, :class:`EnsembleProfiles`, :func:`compare_to` (the error table of
an ensemble against a continuum solution), :func:`make_movie`. They are imported on first
use, so ``import compare`` stays light.
"""

_PUBLIC = {
    "compare_to": "compare.validate",
    "checked_ensemble": "compare.integrity", "check_repeat": "compare.integrity",
    "repeat_profiles": "compare.ensemble", "EnsembleProfiles": "compare.ensemble",
    "make_movie": "compare.movie",
}
__all__ = list(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'compare' has no attribute {name!r}")
