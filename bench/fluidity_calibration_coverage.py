"""Is the jackknife error of the forced-cell amplitude A honest? (issue 20)

    .venv/bin/python bench/fluidity_calibration_coverage.py [--ensembles 40] [--repeats 10]

Synthetic forced cells with a known answer: bin profiles of the steady fluidity model at
A_true = 0.6 under the packaged cell's stresses (tau = 0.022 + 0.0135 cos(2 pi z/H),
p = 0.066), each of ``--repeats`` repeats with independent noise on tau, p and the shear rate
(2 % + 1e-4 of the rate, the DEM's relative size), fitted by
:func:`compare.stats.nonlocal_calibration.fit_fluidity`. Prints the mean quoted jackknife SE
against the standard deviation of the fitted A over the ensembles (their ratio should be
~1), the bias, and the fraction of |A - A_true| < SE (68 % if honest).
"""

import argparse
import os
from types import SimpleNamespace

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from compare.stats.nonlocal_calibration import fit_fluidity, predicted_profile  # noqa: E402
from continuum.rheology import Material  # noqa: E402

MAT = Material(mu_s=0.25, mu_d=0.57, I0=0.13, phi_c=0.813, a=0.275)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ensembles", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args()
    H, hb, A_true = 30.0, 2.0, 0.6
    z = np.arange(1.0, 30.0, 2.0)
    p = np.full(z.size, 0.066)
    tau = 0.022 + 0.0135 * np.cos(2 * np.pi * z / H)
    rate, _ = predicted_profile(z, tau, p, MAT, A_true, H, hb)
    s_rate = 0.02 * rate + 1e-4                  # SE of the mean over repeats
    R = a.repeats
    rng = np.random.default_rng(11)
    A, se = [], []
    for _ in range(a.ensembles):
        reps = {"tau": tau + 2e-4 * rng.standard_normal((R, z.size)),
                "p": p + 5e-4 * rng.standard_normal((R, z.size)),
                "shear_rate": rate + np.sqrt(R) * s_rate * rng.standard_normal((R, z.size))}
        meas = SimpleNamespace(z=z, bin_height=hb, reps=reps,
                               mean={k: v.mean(0) for k, v in reps.items()},
                               se={"shear_rate": reps["shear_rate"].std(0, ddof=1) / np.sqrt(R)})
        f = fit_fluidity(meas, MAT, H)
        A.append(f.A)
        se.append(f.A_se)
    A, se = np.array(A), np.array(se)
    spread = A.std(ddof=1)
    print(f"{a.ensembles} ensembles of {R} repeats, A_true = {A_true}")
    print(f"mean fitted A {A.mean():.4f} (bias {A.mean() - A_true:+.4f} ± "
          f"{spread / np.sqrt(len(A)):.4f})")
    print(f"spread of A over ensembles {spread:.4f}; mean quoted jackknife SE {se.mean():.4f}; "
          f"ratio {se.mean() / spread:.2f}")
    print(f"coverage |A - A_true| < SE: {np.mean(np.abs(A - A_true) < se):.2f} (0.68 if honest)")


if __name__ == "__main__":
    main()
