"""Comparison layer: coarse-graining of DEM frames, DEM vs continuum errors, mu(I)/Phi(I) fit.

Modules: :mod:`compare.frames` (particle arrays), :mod:`compare.coarse_grain` (slab fields,
app. C and (C 1)), :mod:`compare.kernel` (Gaussian/Lucy kernels), :mod:`compare.dump_reader`
(LAMMPS dumps via MDAnalysis), :mod:`compare.ensemble` (per-repeat profiles, mean/std),
:mod:`compare.errors` (the error metric), :mod:`compare.fit` ((2.10), (2.11) fits),
:mod:`compare.table1` (``icidr fit``), :mod:`compare.validate` (``icidr validate``),
:mod:`compare.paper` (``icidr paper``), :mod:`compare.smoke` (``icidr smoke``, ``check_chain``).
"""
