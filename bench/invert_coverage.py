"""Coverage of ``icidr invert``'s intervals with the *real* iCIDR forward model (issue 16,
item 5): the default jackknife is linearised about the best fit (its Jacobian held fixed);
bench/calibration.py measured its coverage only on a linear model. Here each synthetic
ensemble (compare.stats.synthetic: iCIDR nz = 31, t = 0.5-5, 225 values, R = 10, the Figure 8
noise at ``--noise`` times its scatter) is inverted by Gauss-Newton through iCIDR itself, in
the curved mu_d-I0 valley, and the 95 % jackknife intervals are checked against the truth
(Table 1). Parameters "not constrained" count as covering (their interval is the bounds).

    python bench/invert_coverage.py [--n 40] [--noise 1.0]

About 90 iCIDR solves per ensemble (~5 s at nz = 31 with CVODE and numba).
"""

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main():
    import numpy as np

    from compare.stats.forward import PARAMS
    from compare.stats.inversion import invert_data
    from compare.stats.synthetic import SCATTER, Synthetic

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--noise", type=float, default=1.0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    s = Synthetic.build(scatter={k: args.noise * v for k, v in SCATTER.items()})
    rng = np.random.default_rng(51)
    hits, free, done, z = np.zeros(5), np.zeros(5), 0, []
    for i in range(args.n):
        try:
            inv = invert_data(s.data(s.draw(rng)), s.model, profile=True, level=0.95)
        except Exception as e:  # an ensemble whose inversion fails is counted and named
            print(f"ensemble {i}: inversion failed: {type(e).__name__}: {e}", flush=True)
            continue
        done += 1
        for k, nm in enumerate(PARAMS):
            iv = inv.honest.intervals[nm]
            con = inv.honest.constrained(nm)
            free[k] += not con
            hits[k] += (not con) or iv.lo <= s.theta[k] <= iv.hi
        z.append([(inv.theta[k] - s.theta[k]) / inv.honest.errors.get(nm, np.nan)
                  for k, nm in enumerate(PARAMS)])
        if (i + 1) % 5 == 0:
            print(f"{i + 1}/{args.n} ensembles, {time.perf_counter() - t0:.0f} s", flush=True)
    band = 3 * np.sqrt(0.95 * 0.05 / max(done, 1))
    print(f"\ncoverage of the 95 % jackknife intervals through iCIDR ({done} ensembles, noise "
          f"x {args.noise:g}; 0.95 +- {band:.3f} at 3 SE):")
    print("| parameter | coverage | not constrained | median abs(error)/SE |\n|---|---|---|---|")
    za = np.abs(np.array(z))
    for k, nm in enumerate(PARAMS):
        zk = za[:, k][np.isfinite(za[:, k])]
        print(f"| {nm} | {hits[k] / done:.3f} | {free[k] / done:.2f} | "
              + (f"{np.median(zk):.2f} |" if len(zk) else "never constrained |"))
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
