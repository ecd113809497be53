"""icidr: a validation suite for compressible granular rheology in the inertial regime.

Reproduces Schaeffer et al., J. Fluid Mech. 2019 (doi:10.1017/jfm.2019.476). This package
is the neutral place that ``continuum``, ``dem`` and ``compare`` all read: the case schema
(:mod:`icidr.case`), the initial fields (:mod:`icidr.initial`), provenance and atomic
writes (:mod:`icidr.provenance`), the thin command line (:mod:`icidr.cli`) and the argument
helpers of the parts' commands (:mod:`icidr.arguments`).
"""

__version__ = "0.1.0"

from icidr.case import Case, CaseError, load_case, packaged_case  # noqa: E402  (public API)

__all__ = ["load_case", "packaged_case", "Case", "CaseError", "__version__"]
