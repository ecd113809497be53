"""The two time integrators behind :func:`continuum.solver.solve` (``continuum.integrator``).

Both are variable-order BDF methods (the analogue of the paper's ode15s, sec. 3.2) with one
interface: ``advance(t)`` integrates to the output time ``t`` and returns ``(y(t), None)``,
or on blow-up ``(None, reason)`` with ``t_good``, ``y_good`` the last time and state reached
inside the model's domain (finite, 0 < phi < phi_c, :meth:`ShearCellModel.in_domain`);
``stats()`` counts the work. Failure is the integrator's own (it cannot meet the tolerances)
or the step size falling below 10 ulp of t (scipy's floor; CVODE's ``min_step`` at t_end).

``"scipy"``: :class:`scipy.integrate.BDF` (public interface only) with the model's exact
Jacobian, sparse CSC for FD (SuperLU factorisations) and dense for Chebyshev -- the
reference backend. ``"cvode"``: SUNDIALS CVODE (PyPI ``scikit-sundae``, optional), BDF
orders 1-5 with its modified Newton iteration. FD runs in the node-major order of the
unknowns, where the Jacobian is banded (half-bandwidth 5, :attr:`ShearCellModel.bandwidth`),
with CVODE's band LU and its own banded difference-quotient Jacobian (11 right-hand sides
per Jacobian, measured faster than the exact one, whose scikit-sundae template is a full
N x N array); Chebyshev uses LAPACK dense LU with the model's exact dense Jacobian.
"""

from __future__ import annotations

import contextlib
import io
import sys

import numpy as np
from scipy.integrate import BDF

INTEGRATORS = ("cvode", "scipy")
_notice_given = False


def cvode_available() -> bool:
    try:
        import sksundae.cvode  # noqa: F401
    except ImportError:
        return False
    return True


def resolve(name: str) -> str:
    """The integrator a run of ``continuum.integrator = name`` uses: ``"cvode"`` falls back
    to ``"scipy"`` (one notice per process) when scikit-sundae is not installed."""
    global _notice_given
    if name not in INTEGRATORS:
        raise ValueError(f"integrator = {name!r}: allowed {', '.join(map(repr, INTEGRATORS))}")
    if name == "cvode" and not cvode_available():
        if not _notice_given:
            print("icidr: scikit-sundae not installed, continuum.integrator = 'cvode' runs "
                  "scipy's BDF (pip install 'icidr[cvode]' for CVODE)", file=sys.stderr)
            _notice_given = True
        return "scipy"
    return name


class ScipyStepper:
    """scipy's BDF with the exact Jacobian (``jacobian="exact"``), finite differences on the
    known sparsity (``"sparsity"``) or scipy's dense finite differences (``"none"``), stepped
    one step at a time; the state is checked after every step and the outputs are taken
    from the step's dense output."""

    name = "scipy"

    def __init__(self, model, y0, t_end, rtol, atol, jacobian=None):
        jacobian = jacobian or "exact"
        self.nrhs = 0

        def fun(t, y):
            self.nrhs += 1
            return model.rhs(t, y)

        kw = {}
        if jacobian == "exact":
            kw["jac"] = model.jacobian
        elif jacobian == "sparsity":
            kw["jac_sparsity"] = model.sparsity()
        elif jacobian != "none":
            raise ValueError(f"jacobian = {jacobian!r} for the scipy integrator: allowed "
                             "'exact', 'sparsity', 'none'")
        self._bdf = BDF(fun, 0.0, y0, t_end, rtol=rtol, atol=atol, **kw)
        self._in_domain = model.in_domain
        self.t_good, self.y_good = 0.0, np.array(y0, dtype=float)
        self.steps = 0

    def advance(self, t):
        bdf = self._bdf
        while bdf.t < t:
            msg = bdf.step()
            self.steps += 1
            if bdf.status == "failed":
                return None, f"integrator failed: {msg}"
            if not self._in_domain(bdf.y):
                return None, "state non-finite or outside 0 < phi < phi_c"
            self.t_good, self.y_good = bdf.t, bdf.y.copy()
        if bdf.t == t:
            return bdf.y.copy(), None
        return bdf.dense_output()(t), None

    def stats(self):
        return {"steps": self.steps, "rhs_calls": self.nrhs, "jac_calls": self._bdf.njev,
                "lu_calls": self._bdf.nlu}


class CvodeStepper:
    """SUNDIALS CVODE (BDF, modified Newton, direct linear solver) in its normal mode from
    output time to output time, never past ``t_end``. Leaving the domain is found by
    CVODE's root finding on min(phi) and phi_c - max(phi) (terminal events; the events
    function runs once per step, which is how the steps are counted). ``jacobian``:
    ``"dq"`` (CVODE's banded difference quotients; the FD default) or ``"exact"`` (the
    model's dense one; the Chebyshev default)."""

    name = "cvode"

    def __init__(self, model, y0, t_end, rtol, atol, jacobian=None):
        from sksundae.cvode import CVODE

        dense = model.grid.dense
        jacobian = jacobian or ("exact" if dense else "dq")
        if jacobian not in ("exact", "dq"):
            raise ValueError(f"jacobian = {jacobian!r} for the cvode integrator: allowed "
                             "'exact', 'dq'")
        if jacobian == "exact" and not dense:
            raise ValueError("jacobian = 'exact' with the cvode integrator is for the "
                             "Chebyshev scheme; FD uses CVODE's banded difference quotients "
                             "('dq')")
        self.nrhs = self.nevents = 0
        self.t_end = float(t_end)
        if dense:
            self._perm = self._inv = None
            index = model.unknown
            opts = {"linsolver": "lapackdense"}
        else:                                   # node-major unknowns: banded Jacobian
            self._perm = model.band_order
            self._inv = np.empty_like(self._perm)
            self._inv[self._perm] = np.arange(self._perm.size)
            index = model.unknown[self._perm]
            k = model.bandwidth
            opts = {"linsolver": "band", "lband": k, "uband": k}
        rhs = model.rhs
        phi_pos = np.flatnonzero(index < model.n)
        phi_c = model.rheo.mat.phi_c

        def fun(t, y, yp):
            self.nrhs += 1
            rhs(t, y, yp, index)

        def events(t, y, g):
            self.nevents += 1
            phi = y[phi_pos]
            g[0] = phi.min()
            g[1] = phi_c - phi.max()

        events.terminal, events.direction = [True, True], [-1, -1]
        if jacobian == "exact":
            def jac(t, y, yp, JJ):
                JJ[:, :] = model.jacobian(t, y)

            opts["jacfn"] = jac
        self._solver = CVODE(fun, rtol=rtol, atol=atol, max_num_steps=10 ** 7,
                             min_step=10 * np.spacing(self.t_end), max_step=self.t_end,
                             eventsfn=events,
                             num_events=2, **opts)
        self._in_domain = model.in_domain
        y0 = np.array(y0, dtype=float)
        self._call(self._solver.init_step, 0.0, y0 if self._perm is None else y0[self._perm])
        self._events0, self.njev = self.nevents, 0
        self.t_good, self.y_good = 0.0, y0

    def _call(self, f, *args, **kw):
        """Call into CVODE with its printed error lines captured (kept for the message)."""
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            res = f(*args, **kw)
        self.printed = " ".join(buf.getvalue().split())
        return res

    def advance(self, t):
        res = self._call(self._solver.step, float(t), "normal", tstop=self.t_end)
        self.njev = int(res.njev)
        y = res.y if self._inv is None else res.y[self._inv]
        if res.status < 0:
            self.t_good, self.y_good = float(res.t), y      # CVODE returns y(t_n) reached
            return None, f"integrator failed: {res.message} {self.printed}".strip()
        if res.status == 2:                                 # CV_ROOT_RETURN
            self.t_good, self.y_good = float(res.t), y
            return None, "phi reached 0 or phi_c"
        if not self._in_domain(y):
            return None, "state non-finite or outside 0 < phi < phi_c"
        self.t_good, self.y_good = float(res.t), y
        return y, None

    def stats(self):
        return {"steps": self.nevents - self._events0, "rhs_calls": self.nrhs,
                "jac_calls": self.njev}


STEPPERS = {"scipy": ScipyStepper, "cvode": CvodeStepper}
