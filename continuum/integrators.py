"""The two time integrators behind :func:`continuum.solver.solve` (``continuum.integrator``).

Both are variable-order BDF methods (the analogue of the paper's ode15s, sec. 3.2) driven one
step at a time through the same interface, so the blow-up semantics live in one loop:

* ``step()`` advances one internal step and returns ``None`` or the integrator's failure
  message; ``t``, ``y`` are the state after the step; ``at(times)`` interpolates the
  integrator's own dense output inside the last step; ``stats()`` counts the work.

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
    known sparsity (``"sparsity"``) or scipy's dense finite differences (``"none"``)."""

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
        self.steps = 0

    @property
    def t(self):
        return self._bdf.t

    @property
    def y(self):
        return self._bdf.y

    @property
    def done(self):
        return self._bdf.status == "finished"

    def step(self):
        msg = self._bdf.step()
        self.steps += 1
        return (msg or "step failed") if self._bdf.status == "failed" else None

    def at(self, times):
        dense = self._bdf.dense_output()
        return [dense(t) for t in times]

    def stats(self):
        return {"steps": self.steps, "rhs_calls": self.nrhs, "jac_calls": self._bdf.njev,
                "lu_calls": self._bdf.nlu}


class CvodeStepper:
    """SUNDIALS CVODE (BDF, modified Newton, direct linear solver) in one-step mode, stopping
    exactly at ``t_end``. ``jacobian``: ``"dq"`` (CVODE's difference quotients; FD default)
    or ``"exact"`` (the model's; Chebyshev default)."""

    name = "cvode"

    def __init__(self, model, y0, t_end, rtol, atol, jacobian=None):
        from sksundae.cvode import CVODE

        dense = model.grid.dense
        jacobian = jacobian or ("exact" if dense else "dq")
        if jacobian not in ("exact", "dq"):
            raise ValueError(f"jacobian = {jacobian!r} for the cvode integrator: allowed "
                             "'exact', 'dq'")
        self.nrhs = 0
        self.t_end = float(t_end)
        if dense:
            self._perm = None
            index = model.unknown
            opts = {"linsolver": "lapackdense"}
        else:                                   # node-major unknowns: banded Jacobian
            self._perm = model.band_order
            index = model.unknown[self._perm]
            k = model.bandwidth
            opts = {"linsolver": "band", "lband": k, "uband": k}
        rhs = model.rhs

        def fun(t, y, yp):
            self.nrhs += 1
            rhs(t, y, yp, index)

        if jacobian == "exact":
            if not dense:
                raise ValueError("jacobian = 'exact' with the cvode integrator is for the "
                                 "Chebyshev scheme; FD uses CVODE's banded difference "
                                 "quotients ('dq')")

            def jac(t, y, yp, JJ):
                JJ[:, :] = model.jacobian(t, y)

            opts["jacfn"] = jac
        self._solver = CVODE(fun, rtol=rtol, atol=atol, max_num_steps=10 ** 7, **opts)
        y0 = np.asarray(y0, dtype=float)
        self._inv = None
        if self._perm is not None:
            self._inv = np.empty_like(self._perm)
            self._inv[self._perm] = np.arange(self._perm.size)
            y0 = y0[self._perm]
        self._last = self._quiet(self._solver.init_step, 0.0, y0)
        self.steps = 0
        self.message = ""

    def _quiet(self, f, *args, **kw):
        """Call into CVODE with its printed error lines captured (kept for the message)."""
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            res = f(*args, **kw)
        text = " ".join(buf.getvalue().split())
        if text:
            self.message = text
        return res

    @property
    def t(self):
        return float(self._last.t)

    @property
    def y(self):
        y = self._last.y
        return y if self._inv is None else y[self._inv]

    @property
    def done(self):
        return self.t >= self.t_end

    def step(self):
        res = self._quiet(self._solver.step, self.t_end, "onestep", tstop=self.t_end)
        if res.status >= 0 and res.t <= self.t:
            # after an interpolation (:meth:`at`) CVODE first hands back the step it had
            # already taken; the next call takes a new one
            res = self._quiet(self._solver.step, self.t_end, "onestep", tstop=self.t_end)
        self.steps += 1
        if res.status < 0:
            return f"{res.message} {self.message}".strip()
        t_prev, self._last = self.t, res
        if self.t - t_prev < 10 * np.spacing(t_prev):     # scipy BDF's step-size floor
            return (f"step size {self.t - t_prev:.3g} below the spacing of floating-point "
                    f"numbers at t = {t_prev:.6g}")
        return None

    def at(self, times):
        out = []
        for t in times:
            res = self._solver.step(float(t), "normal")     # CVodeGetDky inside the last step
            y = res.y
            out.append(y if self._inv is None else y[self._inv])
        return out

    def stats(self):
        return {"steps": self.steps, "rhs_calls": self.nrhs, "jac_calls": int(self._last.njev)}


STEPPERS = {"scipy": ScipyStepper, "cvode": CvodeStepper}
