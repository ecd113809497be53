"""Trackers: objects that watch a run of :func:`continuum.solver.solve` (py-pde's idea).

``solve`` advances the integrator from output time to output time and hands every tracker
each outcome; the trackers make the :class:`~continuum.solver.Solution`:

* :class:`Outputs` -- the profiles phi, u, w at the output times reached;
* :class:`Diagnostics` -- scalar diagnostics at those times (default: the model's |w|max,
  mass (3.11), dissipation (B 3), max chi (A 18)); each becomes a ``(t)`` variable of
  ``profiles.nc``;
* :class:`BlowUp` -- turns an integrator failure into the result ``status = "blew_up"``
  with t* and the last good state (sec. 3.2), and stops the run;
* :class:`Progress` -- a progress line (simulated time, rate, ETA).

A tracker implements any of ``start(run)``, ``handle(run, t, y, failure) -> bool`` (called
at every output time; ``y`` is the state there or None with ``failure`` the reason; return
True to stop the run) and ``finish(run, sol)`` (write into the solution). A new diagnostic
is a new :class:`Diagnostics` (``solve(case, trackers=[Diagnostics(fn, keys)])``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

FINISHED, BLEW_UP = "finished", "blew_up"
MODEL_DIAGNOSTICS = ("w_max", "mass", "dissipation", "chi_max")


@dataclass
class Run:
    """What trackers see of a run in progress."""

    case: object
    model: object
    stepper: object
    t_end: float
    start: float = field(default_factory=time.perf_counter)
    status: str = FINISHED
    message: str = ""


class Tracker:
    def start(self, run: Run) -> None:
        pass

    def handle(self, run: Run, t: float, y, failure) -> bool:
        return False

    def finish(self, run: Run, sol) -> None:
        pass


class Outputs(Tracker):
    """The states at the output times reached, unpacked into sol.t, phi, u, w."""

    def start(self, run):
        self.times, self.states = [], []

    def handle(self, run, t, y, failure):
        if y is not None:
            self.times.append(t)
            self.states.append(y)
        return False

    def finish(self, run, sol):
        m = run.model
        sol.t = np.array(self.times, dtype=float)
        fields = np.array([m.unpack(y) for y in self.states]).reshape(len(self.states), 3, m.n)
        sol.phi, sol.u, sol.w = (fields[:, k].copy() for k in range(3))
        for name in getattr(m, "extra_fields", ()):     # e.g. the fluidity g at the faces
            sol.extra[name] = np.array([m.extra(y)[name] for y in self.states])


class Diagnostics(Tracker):
    """Scalar diagnostics ``fn(model, y) -> {name: float}`` at the output times reached
    (``keys``: their names, so a run with no output has empty series of them). The
    default, the model's own (:meth:`ShearCellModel.diagnostics`), is evaluated once at
    the end on all the states stacked."""

    def __init__(self, fn=None, keys=MODEL_DIAGNOSTICS):
        self.fn = fn
        self.keys = tuple(keys)

    def start(self, run):
        self.series = {k: [] for k in self.keys}
        self.states = []

    def handle(self, run, t, y, failure):
        if y is None:
            return False
        if self.fn is None:
            self.states.append(y)
        else:
            for k, v in self.fn(run.model, y).items():
                self.series.setdefault(k, []).append(v)
        return False

    def finish(self, run, sol):
        if self.states:
            self.series.update(run.model.diagnostics(np.array(self.states)))
        sol.diagnostics.update({k: np.asarray(v, dtype=float) for k, v in self.series.items()})


class BlowUp(Tracker):
    """An integrator failure (tolerances not met, state non-finite or outside
    0 < phi < phi_c) is a result: status blew_up, t* = the last good time, and stop."""

    def handle(self, run, t, y, failure):
        if failure is None:
            return False
        run.status = BLEW_UP
        run.message = f"{failure} (last good state at t = {run.stepper.t_good:.6g})"
        return True


class Progress(Tracker):
    """A progress line at most every ``every`` seconds; ``show(t, t_end, elapsed)``."""

    def __init__(self, show=None, every: float = 0.5):
        self.show = show or print_progress
        self.every = every

    def start(self, run):
        self.last = run.start

    def handle(self, run, t, y, failure):
        now = time.perf_counter()
        if y is not None and now - self.last > self.every:
            self.show(run.stepper.t_good, run.t_end, now - run.start)
            self.last = now
        return False

    def finish(self, run, sol):
        self.show(run.stepper.t_good, run.t_end, time.perf_counter() - run.start)
        if self.show is print_progress:
            print()


def print_progress(t: float, t_end: float, elapsed: float) -> None:
    """Default progress line: simulated time, rate, ETA."""
    rate = t / elapsed if elapsed > 0 else float("nan")
    eta = (t_end - t) / rate if rate > 0 else float("nan")
    print(f"\r  t = {t:.5g} / {t_end:g}   {rate:.3g} time units/s   ETA {eta:.1f} s   ",
          end="", flush=True)
