"""Models with one extra field at the stress points (faces) of the FD shear cell.

The non-local models of issue 20 (:mod:`continuum.nonlocal_fluidity`,
:mod:`continuum.fluctuation_energy`) add a scalar ``F`` (the fluidity g, the granular
temperature Tg) to iCIDR's (phi, u, w). It lives at the faces, where the stresses are
evaluated, as a cell-centred finite-volume field; the walls of the shear cell are the
symmetry planes of the periodic Lees-Edwards cell (point reflection about z = 0 and H/2),
where a scalar is even, so its gradient vanishes there (ghost faces mirror the first ones).
The unknowns are ``[phi, u, w]`` of :class:`continuum.model.ShearCellModel` followed by F
(N - 1); the conservation laws are the same :func:`continuum.rates.transport_rates`, so the
mass is conserved to round-off. A subclass gives :meth:`FaceFieldModel.face_rates` (the
node rates and F's rate), :meth:`FaceFieldModel.face_stresses` and
:meth:`FaceFieldModel.initial_face`; the Jacobian is exact, by complex-step derivatives
of the right-hand side on groups of columns that share no row (20 complex evaluations
whatever Nz). FD only; scipy's BDF (no compiled kernel for CVODE: ``continuum.integrator
= "cvode"`` runs scipy).
"""

from __future__ import annotations

import numpy as np

from continuum import complex_step
from continuum.grids.fd import FDRecord
from continuum.grid import grid_from_case
from continuum.model import ShearCellModel
from continuum.rheology import rheology_from_case



MODELS: dict = {}   # continuum.rheology name -> its model class (registered by subclassing)


class FaceFieldModel:
    """The shear cell with one extra field at the faces (module doc). A subclass with a
    ``rheology`` name registers itself in :data:`MODELS`, which
    :func:`continuum.solver.model_from_case` reads."""

    rheology = ""                   # the continuum.rheology name this model runs
    field = ""                      # the extra field's name (Solution.extra key)
    extra_fields: tuple = ()        # (field,), set per instance
    integrators = ("scipy",)
    band_order = bandwidth = None

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.rheology:
            MODELS[cls.rheology] = cls

    def __init__(self, grid, rheology, u_top: float = 1.0):
        if not isinstance(grid.params, FDRecord):
            raise ValueError(f"continuum.rheology = {rheology.name!r} needs continuum.scheme "
                             f"= 'fd' (got a {type(grid).__name__})")
        self.base = ShearCellModel(grid, rheology, u_top)
        self._bind(grid, rheology, u_top)
        self.nb = self.base.size
        self.size = self.nb + grid.n - 1
        self.unknown = self.base.unknown
        self._groups, self._rows = self._colouring()

    def _bind(self, grid, rheology, u_top: float = 1.0) -> None:
        self.grid, self.rheo, self.n, self.u_top = grid, rheology, grid.n, float(u_top)
        self.extra_fields = (self.field,)
        self.read_parameters(rheology.mat)

    @classmethod
    def from_case(cls, case):
        return cls(grid_from_case(case), rheology_from_case(case))

    periodic = False   # its equations also run on the periodic grid (the forced cell)

    @classmethod
    def equations(cls, grid, rheology) -> "FaceFieldModel":
        """The model's field equations alone on ``grid`` (:meth:`face_rates`,
        :meth:`face_stresses`, :meth:`initial_face`, :meth:`local_face`), without the shear
        cell's walls, state, Jacobian colouring or compiled kernel: what another geometry
        (:class:`continuum.forced_cell.ForcedCellModel`) runs and what
        :mod:`continuum.stability` linearises on its local patches."""
        self = cls.__new__(cls)
        self._bind(grid, rheology)
        return self

    # -- state ------------------------------------------------------------------------------
    def full(self, y, dtype=None):
        return self.base.walls.full(y[:self.nb], dtype), y[self.nb:]

    def unpack(self, y):
        phi, u, w = self.base.walls.full(y[:self.nb], y.dtype)
        return phi, u, w

    def extra(self, y) -> dict:
        """{field: its values at the faces (grid.stress_z)}."""
        return {self.field: np.asarray(y[self.nb:]).copy()}

    # -- what a subclass gives ----------------------------------------------------------------
    def read_parameters(self, mat) -> None:
        """Read the model's [material] parameters."""

    def face_rates(self, Y, F):
        """((3, N) node rates, (N - 1,) rate of F) of the fields Y and the face field F."""
        raise NotImplementedError

    def face_stresses(self, phis, u_z, w_z, F):
        """(T, S) at the faces."""
        raise NotImplementedError

    def initial_face(self, phi, u, w):
        """F at the faces of the initial fields (its local equilibrium)."""
        raise NotImplementedError

    def local_face(self, phis, u_z, w_z):
        """F in local equilibrium with (phi, u_z, w_z) at the faces: its uniform steady value,
        where F's rate vanishes for uniform fields (the base state of
        :func:`continuum.stability.patch_symbol`)."""
        raise NotImplementedError

    def initial_state(self, field):
        z = self.grid.z
        phi, u, w = field.phi(z), field.u(z), field.w(z)
        return np.concatenate((self.base.pack(phi, u, w), self.initial_face(phi, u, w)))

    def in_domain(self, y) -> bool:
        """The base model's domain and F > 0."""
        return bool(self.base.in_domain(y[:self.nb]) and np.all(y[self.nb:] > 0))

    def mass_weights(self):
        m = np.zeros(self.size)
        m[:self.nb] = self.base.mass_weights()
        return m

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y, out=None, index=None):
        Y, F = self.full(y, np.result_type(y, float))
        R, G = self.face_rates(Y, F)
        res = np.concatenate((R.reshape(-1)[self.unknown], G))
        if out is not None:
            out[:] = res
            return out
        return res

    # -- Jacobian: complex step on groups of columns that share no row ---------------------
    def _positions(self):
        node = (self.unknown % self.n).astype(float)
        field = self.unknown // self.n
        faces = np.arange(self.n - 1) + 0.5
        return np.concatenate((node, faces)), np.concatenate((field, np.full(self.n - 1, 3)))

    def _colouring(self):
        return complex_step.colouring(*self._positions())

    def jacobian(self, t, y):
        """The exact Jacobian (CSC) by the complex step (:mod:`continuum.complex_step`)."""
        return complex_step.jacobian(lambda v: self.rhs(0.0, v), y, self._groups, self._rows)

    def sparsity(self):
        return complex_step.sparsity(self._rows, self.size)

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostics(self, y):
        """:meth:`ShearCellModel.diagnostics` with this model's stresses, plus the smallest
        value of the extra field (``<field>_min``); floats, or arrays for stacked states."""
        y = np.asarray(y)
        F = y[..., self.nb:]
        out = self.base.diagnostics(y[..., :self.nb],
                                    lambda phis, uz, wz: self.face_stresses(phis, uz, wz, F))
        low = F.min(axis=-1)
        out[f"{self.field}_min"] = float(low) if np.ndim(low) == 0 else low
        return out
