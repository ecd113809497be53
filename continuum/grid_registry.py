"""The registry of discretisations (``continuum.scheme``): a grid class subclasses
:class:`Grid` with its scheme name, its parameter record type and whether the compiled
right-hand side (:mod:`continuum.jit`) covers it, and is registered by that::

    class FDGrid(Grid, scheme="fd", record=FDRecord, compiled=True,
                 doc="finite differences, flux form"): ...

:mod:`continuum.grid` reads :data:`GRIDS` (scheme -> class) and :data:`RECORDS` (record type
-> the grid's module, whose functions are the right-hand side's operators);
:mod:`continuum.jit` reads :data:`COMPILED`; the case schema's choices of
``continuum.scheme`` are :func:`continuum.grids.scheme_choices` (the ``icidr.choices``
entry point of pyproject.toml, as the core cannot import continuum). A grid defined
outside :mod:`continuum.grids` registers when its module is imported. This
module imports nothing of continuum, so the grid modules can import it without a cycle.
"""

from __future__ import annotations

import sys

GRIDS: dict = {}      # scheme name -> grid class
RECORDS: dict = {}    # record type -> the module defining the grid's operator functions
COMPILED: list = []   # record types the compiled right-hand side covers


class Grid:
    """Base of the grid classes (the interface is :mod:`continuum.grid`'s docstring)."""

    scheme = ""
    doc = ""

    def __init_subclass__(cls, *, scheme: str, record, compiled: bool = False, doc: str = "",
                          **kw):
        super().__init_subclass__(**kw)
        cls.scheme, cls.doc = scheme, doc
        GRIDS[scheme] = cls
        RECORDS[record] = sys.modules[cls.__module__]
        if compiled and record not in COMPILED:
            COMPILED.append(record)

    # the right-hand side's operators as methods: the grid module's functions of its record
    def _op(self, name):
        return getattr(RECORDS[type(self.params)], name)

    def to_stress_points(self, phi):
        return self._op("to_stress_points")(phi, self.params)

    def gradient(self, f):
        return self._op("gradient")(f, self.params)

    def div(self, F):
        return self._op("div")(F, self.params)

    def mass_flux(self, phi, w):
        return self._op("mass_flux")(phi, w, self.params)

    def nodal_from_gradient(self, w, Z):
        return self._op("nodal_from_gradient")(w, Z, self.params)

