"""LAMMPS driver for the 2-D polydisperse-disk shear cell (Schaeffer et al. 2019, appendix C).

``from dem import run_ensemble``; see :mod:`dem.ensemble` (repeats, resume), :mod:`dem.deck`
(the LAMMPS input deck), :mod:`dem.velocity_field` (section 6 velocity replacement).
"""

from dem.ensemble import EnsembleResult, RepeatResult, run_ensemble

__all__ = ["run_ensemble", "RepeatResult", "EnsembleResult"]
