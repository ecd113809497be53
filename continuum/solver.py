"""Time integration: scipy's BDF (the analogue of the paper's ode15s) with the exact Jacobian.

:func:`solve` steps ``scipy.integrate.BDF`` itself so that **blow-up is a result**: when
the integrator cannot meet its tolerances (step size underflow, the paper's "integration
tolerances can no longer be met", sec. 3.2), or the state goes non-finite or leaves the
model's domain 0 < phi < phi_c, the run stops with ``status = "blew_up"``, ``t_end = t*``
(the last time reached with a good state) and that last good state. Profiles at the case's
output times are taken from BDF's dense output.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import BDF
from scipy.linalg.lapack import dgbtrf, dgbtrs

from continuum.model import ShearCellModel
from icidr.initial import InitialField

FINISHED, BLEW_UP = "finished", "blew_up"


@dataclass
class Solution:
    """Profiles at output times (nt, nz), the run's status and diagnostics (nt,)."""

    t: np.ndarray
    z: np.ndarray
    phi: np.ndarray
    u: np.ndarray
    w: np.ndarray
    status: str
    t_end: float
    diagnostics: dict = field(default_factory=dict)
    case: object = None
    message: str = ""
    last_state: dict = field(default_factory=dict)  # phi, u, w at t_end (last good state)
    stats: dict = field(default_factory=dict)       # steps, rhs and Jacobian calls, wall time


class BandedBDF(BDF):
    """scipy's BDF with the Newton matrices I - c J in LAPACK band storage (gbtrf/gbtrs).

    ``model.jacobian_band`` gives J with half-bandwidth k in the node-major order
    ``model.band_order`` (k = 5 for FD), already in the (3k+1, n) layout of gbtrf, so
    ``I - c J`` is an array operation and each factorisation costs O(N k^2). Error control,
    order selection and Jacobian reuse are scipy's; only ``J``, ``I``, ``lu`` and
    ``solve_lu`` (attributes set by ``BDF.__init__``) are replaced.
    """

    def __init__(self, fun, t0, y0, t_bound, *, model, **kw):
        super().__init__(fun, t0, y0, t_bound, jac=model.jacobian, **kw)
        n, k = self.n, model.bandwidth
        order = model.band_order

        def jac(t, y):
            self.njev += 1
            return model.jacobian_band(t, y)

        self.jac = jac
        self.J = model.jacobian_band(t0, self.y)
        eye = np.zeros((3 * k + 1, n))
        eye[2 * k] = 1.0
        self.I = eye

        def lu(A):
            self.nlu += 1
            lub, piv, info = dgbtrf(A, k, k, overwrite_ab=True)
            if info < 0:
                raise ValueError(f"dgbtrf: illegal argument {-info}")
            return lub, piv, info

        def solve_lu(LU, b):
            lub, piv, info = LU
            if info > 0:                      # exactly singular: let Newton fail and retry
                return np.full_like(b, np.nan)
            x, _ = dgbtrs(lub, k, k, b[order], piv)
            out = np.empty_like(x)
            out[order] = x
            return out

        self.lu, self.solve_lu = lu, solve_lu


def print_progress(t: float, t_end: float, elapsed: float) -> None:
    """Default progress line: simulated time, rate, ETA."""
    rate = t / elapsed if elapsed > 0 else float("nan")
    eta = (t_end - t) / rate if rate > 0 else float("nan")
    print(f"\r  t = {t:.5g} / {t_end:g}   {rate:.3g} time units/s   ETA {eta:.1f} s   ",
          end="", flush=True)


def solve(case, *, progress=None, jacobian: str = "exact", model=None) -> Solution:
    """Integrate ``case`` from its initial field to ``case.continuum.t_end``.

    ``progress``: None, True (print a progress line) or ``callable(t, t_end, elapsed)``.
    ``jacobian``: ``"exact"`` (default), ``"sparsity"`` (finite differences on the known
    band structure) or ``"none"`` (scipy's dense finite-difference Jacobian; benchmark
    baseline only).
    """
    c = case.continuum
    model = model or ShearCellModel.from_case(case)
    y0 = model.initial_state(InitialField.from_case(case))
    t_out = np.asarray(case.output_times, dtype=float)
    mat = model.rheo.mat
    if progress is True:
        progress = print_progress

    kw = {}
    if jacobian == "exact":
        kw["jac"] = model.jacobian
    elif jacobian == "sparsity":
        kw["jac_sparsity"] = model.sparsity()
    elif jacobian != "none":
        raise ValueError(f"jacobian = {jacobian!r}: allowed 'exact', 'sparsity', 'none'")
    counts = {"rhs": 0}

    def fun(t, y):
        counts["rhs"] += 1
        return model.rhs(t, y)

    def good(y):
        phi = y[:model.n]
        return bool(np.all(np.isfinite(y)) and np.all(phi > 0) and np.all(phi < mat.phi_c))

    start = time.perf_counter()
    with np.errstate(all="ignore"):
        if jacobian == "exact" and not model.grid.dense:
            bdf = BandedBDF(fun, 0.0, y0, c.t_end, rtol=c.rtol, atol=c.atol, model=model)
        else:
            bdf = BDF(fun, 0.0, y0, c.t_end, rtol=c.rtol, atol=c.atol, **kw)
    states, times = [], []
    k = 0
    while k < len(t_out) and t_out[k] <= 0.0:
        states.append(y0.copy())
        times.append(t_out[k])
        k += 1
    status, message = FINISHED, ""
    t_last, y_last = 0.0, y0.copy()
    steps, last_print = 0, start
    while True:
        if bdf.status != "running":
            break
        with np.errstate(all="ignore"):
            msg = bdf.step()
        steps += 1
        if bdf.status == "failed":
            status, message = BLEW_UP, f"integrator failed at t = {bdf.t:.6g}: {msg}"
            break
        if not good(bdf.y):
            status, message = BLEW_UP, (f"state non-finite or outside 0 < phi < phi_c after "
                                        f"t = {t_last:.6g}")
            break
        if k < len(t_out) and t_out[k] <= bdf.t:
            dense = bdf.dense_output()
            while k < len(t_out) and t_out[k] <= bdf.t:
                states.append(dense(t_out[k]))
                times.append(t_out[k])
                k += 1
        t_last, y_last = bdf.t, bdf.y.copy()
        now = time.perf_counter()
        if progress is not None and now - last_print > 0.5:
            progress(t_last, c.t_end, now - start)
            last_print = now
    elapsed = time.perf_counter() - start
    if progress is not None:
        progress(t_last, c.t_end, elapsed)
        if progress is print_progress:
            print()
    return _assemble(case, model, np.array(times), states, status, t_last, y_last, message,
                     {"steps": steps, "rhs_calls": counts["rhs"], "jac_calls": bdf.njev,
                      "lu_calls": bdf.nlu, "wall_time": elapsed})


def _assemble(case, model, t, states, status, t_end, y_last, message, stats) -> Solution:
    nz = model.n
    phi = np.empty((len(t), nz))
    u = np.empty((len(t), nz))
    w = np.empty((len(t), nz))
    diags: dict[str, list] = {}
    for i, y in enumerate(states):
        phi[i], u[i], w[i] = model.unpack(y)
        for key, v in model.diagnostics(y).items():
            diags.setdefault(key, []).append(v)
    if not states:
        diags = {k: [] for k in ("w_max", "mass", "dissipation", "chi_max")}
    p_last, u_last, w_last = model.unpack(y_last)
    return Solution(t=t, z=model.grid.z.copy(), phi=phi, u=u, w=w, status=status,
                    t_end=float(t_end), diagnostics={k: np.asarray(v) for k, v in diags.items()},
                    case=case, message=message,
                    last_state={"phi": p_last.copy(), "u": u_last.copy(), "w": w_last.copy()},
                    stats=stats)
