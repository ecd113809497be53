"""The continuum twin of the forced DEM cell (Kolmogorov flow, ``icidr kolmogorov``): the
periodic Lees–Edwards cell with the body force of ``[forcing]``, no walls.

The DEM cell is periodic with the Lees–Edwards shift u(z + H) = u(z) + V0 and a body force
per unit mass f_x = F sin(2 pi n z/H), from which the DEM removes the instantaneous mean
force each step (``forcing.amplitude``, ``forcing.mode``; ``dem/commands.py``). Here, on
the periodic grid (:mod:`continuum.grids.periodic`, ``continuum.scheme = "periodic"``),

    phi_t = -(phi w)_z,
    u'_t  = T_z/phi - w (1/H + u'_z) + f - <phi f>/<phi>,
    w_t   = S_z/phi - w w_z,

with u' = u - z/H periodic, <.> the mean over the cell: the conservation laws of
:func:`continuum.rates.transport_rates` with the stresses of the local rheology
(``continuum.rheology`` = 'icidr', 'muI') or of a model with an extra field whose equations
are written for any grid (:attr:`continuum.face_field.FaceFieldModel.periodic`: the
fluidity and the fluctuation-energy models), plus the force, whose phi-weighted mean is
removed as the DEM removes the mean force; the mass h sum phi is conserved to round-off. In a steady state w = 0 and the force balance is T_z = -phi (f - <phi f>/<phi>)
at every node, the DEM's steady force balance (``icidr kolmogorov``). Steady and transient:
the run from the case's initial field (u = z/H for 'steady') to ``continuum.t_end``.
Outputs: u is the full velocity u' + z/H on the nodes z_i = i H/N. Jacobian by the complex
step on groups of columns that share no row (the ring's wrap-around taken into account);
scipy's BDF.
"""

from __future__ import annotations

import numpy as np

from continuum import complex_step
from continuum.face_field import MODELS
from continuum.grid import grid_from_case
from continuum.model import field_diagnostics
from continuum.rates import rates
from continuum.rheology import rheology_from_case
from icidr import forms
from icidr.case import CaseError


class ForcedCellModel:
    """The forced periodic cell (module doc): unknowns [phi, u', w] on the N nodes, then
    the extra field (if any) on the N faces."""

    integrators = ("scipy",)
    band_order = bandwidth = None

    def __init__(self, grid, rheology, equations=None, amplitude: float = 0.0,
                 mode: int = 1):
        if not getattr(grid, "periodic", False):
            raise ValueError("the forced cell needs the periodic grid (continuum.scheme = "
                             "'periodic')")
        self.grid, self.rheo, self.n = grid, rheology, grid.n
        self.equations = equations
        self.extra_fields = (equations.field,) if equations is not None else ()
        n = grid.n
        self.size = 3 * n + (n if equations is not None else 0)
        self.unknown = np.arange(3 * n)
        self.force = amplitude * np.sin(2 * np.pi * mode * grid.z / grid.H)
        pos = np.concatenate((np.tile(np.arange(n, dtype=float), 3), np.arange(n) + 0.5))
        pos, field = pos[:self.size], np.repeat(np.arange(4), n)[:self.size]
        self._groups, self._rows = complex_step.colouring(pos, field, float(n))

    @classmethod
    def from_case(cls, case):
        name = case.continuum.rheology
        grid, rheo = grid_from_case(case), rheology_from_case(case)
        equations = None
        if name in MODELS:
            if not MODELS[name].periodic:
                ok = [k for k in forms.RHEOLOGIES if k not in MODELS or MODELS[k].periodic]
                raise CaseError(f"continuum.rheology = {name!r} is not written for "
                                "continuum.scheme = 'periodic' (the forced cell); allowed "
                                f"there: {', '.join(repr(k) for k in ok)}")
            equations = MODELS[name].equations(grid, rheo)
        return cls(grid, rheo, equations, case.forcing.amplitude, case.forcing.mode)

    # -- state ------------------------------------------------------------------------------
    def fields(self, y):
        """(Y, F): (phi, u', w) stacked (..., 3, N) and the extra field (..., N) or None."""
        n = self.n
        Y = np.reshape(y[..., :3 * n], np.shape(y)[:-1] + (3, n))
        return Y, (y[..., 3 * n:] if self.equations is not None else None)

    def unpack(self, y):
        """(phi, u, w) on the nodes, u = u' + z/H the full velocity."""
        Y, _ = self.fields(np.asarray(y))
        return Y[0], Y[1] + self.grid.z / self.grid.H, Y[2]

    def extra(self, y) -> dict:
        return {self.equations.field: np.asarray(y[3 * self.n:]).copy()} if self.equations else {}

    def initial_state(self, field):
        z = self.grid.z
        phi, u, w = field.phi(z), field.u(z) - z / self.grid.H, field.w(z)
        parts = [phi, u, w]
        if self.equations is not None:
            parts.append(self.equations.initial_face(phi, u, w))
        return np.concatenate(parts)

    def in_domain(self, y) -> bool:
        phi = y[:self.n]
        ok = np.all(np.isfinite(y)) and phi.min() > 0 and phi.max() < self.rheo.mat.phi_c
        return bool(ok and (self.equations is None or np.all(y[3 * self.n:] > 0)))

    def mass_weights(self):
        m = np.zeros(self.size)
        m[:self.n] = self.grid.weights
        return m

    # -- right-hand side --------------------------------------------------------------------
    def rhs(self, t, y, out=None, index=None):
        Y, F = self.fields(y)
        if self.equations is None:
            R, G = rates(Y, self.grid.params, self.rheo.params), None
        else:
            R, G = self.equations.face_rates(Y, F)
        phi = Y[0]
        R[1] += self.force - (phi @ self.force) / np.sum(phi)
        res = R.reshape(-1) if G is None else np.concatenate((R.reshape(-1), G))
        if out is not None:
            out[:] = res
            return out
        return res

    def jacobian(self, t, y):
        """The exact Jacobian (CSC) by the complex step on the ring's column groups."""
        return complex_step.jacobian(lambda v: self.rhs(0.0, v), y, self._groups, self._rows)

    def sparsity(self):
        return complex_step.sparsity(self._rows, self.size)

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostics(self, y):
        """:func:`continuum.model.field_diagnostics` with the model's stresses (and the
        extra field's smallest value, ``<field>_min``)."""
        Y, F = self.fields(np.asarray(y))
        stresses = None
        if self.equations is not None:
            def stresses(phis, uz, wz):
                return self.equations.face_stresses(phis, uz, wz, F)
        out = field_diagnostics(self.grid, self.rheo, Y[..., 0, :], Y[..., 1, :],
                                Y[..., 2, :], stresses)
        if F is not None:
            low = F.min(axis=-1)
            out[f"{self.equations.field}_min"] = float(low) if np.ndim(low) == 0 else low
        return out


def steady_state(model: ForcedCellModel, y0, *, tol: float = 1e-11, max_iter: int = 50):
    """The steady forced cell by Gauss–Newton from ``y0`` (e.g. the end of a run): rhs = 0
    together with what fixes the steady family's free directions, each kept at its value in
    ``y0``: the mass, the mean of u' (a shift of u' changes no rate), the mean of w and,
    for even N, the amplitude of the node-to-node alternation of phi (invisible to the
    face means the stresses read, and transported unchanged while w = 0). The augmented
    system is solved in the least-squares sense (dense; N <= a few hundred). Returns the
    state; RuntimeError when it does not converge."""
    n = model.n
    y = np.array(y0, dtype=float)
    C = np.zeros((4, model.size))
    C[0, :n] = 1.0
    C[1, n:2 * n] = 1.0 / n
    C[2, 2 * n:3 * n] = 1.0 / n
    if n % 2 == 0:
        C[3, :n] = (-1.0) ** np.arange(n) / n
    target = C @ y
    for _ in range(max_iter):
        res = np.concatenate((model.rhs(0.0, y), C @ y - target))
        J = np.vstack((model.jacobian(0.0, y).toarray(), C))
        step = np.linalg.lstsq(J, -res, rcond=None)[0]
        y = y + step
        if np.max(np.abs(step)) <= tol * max(1.0, np.max(np.abs(y))):
            return y
    raise RuntimeError(f"steady_state: no convergence in {max_iter} Gauss-Newton steps")
