"""Time integration of the method-of-lines system (the analogue of the paper's ode15s).

:func:`solve` steps an integrator (:mod:`continuum.integrators`: SUNDIALS CVODE or scipy's
BDF, ``continuum.integrator``) itself so that **blow-up is a result**: when the integrator
cannot meet its tolerances (the paper's "integration tolerances can no longer be met",
sec. 3.2), or the state goes non-finite or leaves the model's domain 0 < phi < phi_c, the
run stops with ``status = "blew_up"``, ``t_end = t*`` (the last time reached with a good
state) and that last good state. Profiles at the case's output times are interpolated from
the integrator's dense output within each step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from continuum.integrators import STEPPERS, resolve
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
    integrator: str = ""                            # the backend that ran ("cvode", "scipy")


def print_progress(t: float, t_end: float, elapsed: float) -> None:
    """Default progress line: simulated time, rate, ETA."""
    rate = t / elapsed if elapsed > 0 else float("nan")
    eta = (t_end - t) / rate if rate > 0 else float("nan")
    print(f"\r  t = {t:.5g} / {t_end:g}   {rate:.3g} time units/s   ETA {eta:.1f} s   ",
          end="", flush=True)


def solve(case, *, progress=None, jacobian: str | None = None, model=None,
          integrator: str | None = None) -> Solution:
    """Integrate ``case`` from its initial field to ``case.continuum.t_end``.

    ``integrator``: overrides ``case.continuum.integrator`` ("cvode" | "scipy"; "cvode"
    runs scipy when scikit-sundae is absent, see :func:`continuum.integrators.resolve`).
    ``progress``: None, True (print a progress line) or ``callable(t, t_end, elapsed)``.
    ``jacobian``: None (the backend's default) or, for scipy, ``"exact"`` (default),
    ``"sparsity"`` (finite differences on the known band structure) or ``"none"`` (dense
    finite differences; benchmark baseline only); cvode always uses the exact Jacobian.
    """
    c = case.continuum
    model = model or ShearCellModel.from_case(case)
    y0 = model.initial_state(InitialField.from_case(case))
    t_out = np.asarray(case.output_times, dtype=float)
    name = resolve(integrator or c.integrator)
    if progress is True:
        progress = print_progress

    start = time.perf_counter()
    with np.errstate(all="ignore"):
        stepper = STEPPERS[name](model, y0, c.t_end, c.rtol, c.atol, jacobian=jacobian)
    targets = np.unique(np.append(t_out[t_out > 0.0], c.t_end))
    states = {t: y0.copy() for t in t_out[t_out <= 0.0]}
    status, message = FINISHED, ""
    last_print = start
    for t in targets:
        with np.errstate(all="ignore"):
            y, failure = stepper.advance(t)
        if failure is not None:
            status = BLEW_UP
            message = f"{failure} (last good state at t = {stepper.t_good:.6g})"
            break
        states[t] = y
        now = time.perf_counter()
        if progress is not None and now - last_print > 0.5:
            progress(stepper.t_good, c.t_end, now - start)
            last_print = now
    elapsed = time.perf_counter() - start
    if progress is not None:
        progress(stepper.t_good, c.t_end, elapsed)
        if progress is print_progress:
            print()
    times = [t for t in t_out if t in states]
    sol = _assemble(case, model, np.array(times), [states[t] for t in times], status,
                    stepper.t_good, stepper.y_good, message,
                    {**stepper.stats(), "wall_time": elapsed})
    sol.integrator = name
    return sol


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
