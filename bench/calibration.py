"""Calibration of the statistical comparison on synthetic ensembles (compare.stats.synthetic):
acceptance of the truth, p-value histogram, power curve, coverage of the inversion's 95 %
intervals (Fisher vs jackknife errors). Prints the numbers quoted in docs/validate.md; the slow
tests (tests/test_compare_calibration.py) assert them.

    python bench/calibration.py [--n 200]
"""

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--coverage-only", action="store_true")
    args = ap.parse_args()
    n = args.n
    t0 = time.perf_counter()
    if not args.coverage_only:
        tests_and_power(n)
    coverage(n)
    print(f"wall {time.perf_counter() - t0:.0f} s")


def tests_and_power(n):
    import numpy as np

    from compare.stats.consistency import INCONSISTENT, consistency_test
    from compare.stats.forward import PARAMS
    from compare.stats.synthetic import Synthetic

    s = Synthetic.build()
    J = s.model.jacobian(s.theta)
    F = s.fisher(J)
    rng = np.random.default_rng(21)
    res = [consistency_test(s.draw(rng) - s.mu0) for _ in range(n)]
    acc = np.mean([r.verdict != INCONSISTENT for r in res])
    se = np.sqrt(0.01 * 0.99 / n)
    print(f"null ({n} ensembles, alpha = 0.01): acceptance {acc:.3f} (expected 0.990 +- "
          f"{3 * se:.3f} at 3 SE)")
    p = np.array([r.p_value for r in res])
    print("p-value histogram (10 bins): " + " ".join(map(str, np.histogram(p, 10, (0, 1))[0])))
    for name in ("a", "phi_c"):
        k = PARAMS.index(name)
        curve = []
        for ksd in (4, 8, 12, 16):
            th = s.theta.copy()
            th[k] += ksd / np.sqrt(F[k, k])
            mu = s.model(th).ravel()
            m = max(n // 2, 50)
            rej = np.mean([consistency_test(s.draw(rng, mean=mu) - s.mu0).verdict ==
                           INCONSISTENT for _ in range(m)])
            curve.append(f"{ksd} SD: {rej:.2f}")
        print(f"power, {name} alone offset by k Fisher SD ({m} ensembles each): "
              + ", ".join(curve))


def coverage(n):
    import numpy as np

    from compare.stats.forward import PARAMS
    from compare.stats.inversion import LinearModel, invert_data
    from compare.stats.synthetic import SCATTER, Synthetic

    rng = np.random.default_rng(22)
    s2 = Synthetic.build(scatter={k: 1e-3 * v for k, v in SCATTER.items()})
    J2 = s2.model.jacobian(s2.theta)
    lm = LinearModel(PARAMS, s2.theta, s2.mu0, J2)
    hj, hf = np.zeros(5), np.zeros(5)
    for _ in range(n):
        inv = invert_data(s2.data(s2.draw(rng)), lm, profile=False, level=0.95)
        for k, nm in enumerate(PARAMS):
            iv = inv.honest.intervals[nm]
            hj[k] += iv.lo <= s2.theta[k] <= iv.hi
            sd = np.sqrt(inv.result.cov[k, k])  # Fisher SD (errors[] is NaN without profiles)
            hf[k] += abs(inv.theta[k] - s2.theta[k]) <= 1.96 * sd
    band = 3 * np.sqrt(0.95 * 0.05 / n)
    print(f"coverage of 95 % intervals, linearised model ({n} ensembles; 0.95 +- {band:.3f}):")
    print("  jackknife (t_9): " + ", ".join(f"{nm} {h / n:.3f}" for nm, h in zip(PARAMS, hj)))
    print("  Fisher (1.96 SD): " + ", ".join(f"{nm} {h / n:.3f}" for nm, h in zip(PARAMS, hf)))


if __name__ == "__main__":
    main()
