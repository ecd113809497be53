"""When is the sheared cell steady? A plateau test on the series of the steady window.

The steady stage starts from u = z/H, w = 0 with zero granular temperature; the
temperature, pressure and shear stress then rise to a plateau (at phi0 = 0.78, N = 900,
H = 30 the 2-unit running mean of the kinetic energy is within 10 % of its window mean by
t = 5.5-9.1 in 10 repeats, a strain of 0.2-0.3; mu settles within a strain of about 1), so
the default ``dem.steady_time`` = 70 with the verdict over its last 25 leaves a margin. This
per-repeat verdict is a first check; the ensemble's drift tests (the window's halves and the
window against the one before it, t-tests over the repeats) are in
:mod:`compare.stats.rheometry`. The verdict is taken over the last ``dem.steady_window``:

* the window is cut into two halves, each into ``blocks`` blocks of block-averaged rows;
* for the pressure, the shear stress and the fluctuation kinetic energy, Welch's t-test of
  the block means of the first half against those of the second must not detect a drift
  (p-value above ``p_min`` = 1e-3): no drift within the noise;
* and every value must be finite and positive (pressure, shear stress, kinetic energy).

The verdict uses cell averages. The mean velocity profile of a single repeat carries slow
shear modes (decay time ~ H^2/(4 pi^2 nu) ~ 7 at H = 30, nu ~ 3), so judging *its*
linearity needs windows much longer than that (tests/test_dem_slow.py uses 120).

A repeat that fails the test is still kept; run.json records ``steady: false`` with the
figures and the ensemble prints a warning (lengthen ``dem.steady_time``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

QUANTITIES = ("pressure", "shear_stress", "kinetic_energy")


@dataclass(frozen=True)
class Verdict:
    steady: bool
    window: tuple[float, float]
    means: dict
    p_drift: dict  # p-value of Welch's t-test, first half vs second half of the window
    reason: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def judge(t, series: dict, window: float, *, blocks: int = 5, p_min: float = 1e-3) -> Verdict:
    """Plateau verdict over the last ``window`` of the times ``t`` (see module doc)."""
    from scipy.stats import ttest_ind

    t = np.asarray(t, dtype=float)
    sel = t >= t[-1] - window if len(t) else np.zeros(0, bool)
    means, pvals, reasons = {}, {}, []
    if sel.sum() < 2 * blocks:
        return Verdict(False, (float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) else 0.0),
                       {}, {}, f"only {int(sel.sum())} series rows in the window")
    for q in QUANTITIES:
        x = np.asarray(series[q], dtype=float)[sel]
        means[q] = float(np.mean(x))
        if not np.all(np.isfinite(x)):
            reasons.append(f"{q} not finite")
            continue
        if means[q] <= 0:
            reasons.append(f"mean {q} = {means[q]:.3g} <= 0")
        first, second = ([c.mean() for c in np.array_split(h, blocks)]
                         for h in np.array_split(x, 2))
        pvals[q] = float(ttest_ind(first, second, equal_var=False).pvalue)
        if not pvals[q] > p_min:
            reasons.append(f"{q} drifts between the halves of the window (p = {pvals[q]:.2g})")
    return Verdict(not reasons, (float(t[sel][0]), float(t[sel][-1])), means, pvals,
                   "; ".join(reasons))
