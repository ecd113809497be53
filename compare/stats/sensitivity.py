"""What an experiment constrains: sensitivities and the Fisher matrix of the material.

For theta = (mu_s, mu_d, I0, phi_c, a) (Table 1, (2.10), (2.11)) the derivative J of the
bin-averaged iCIDR profiles at the DEM's times and bins (:meth:`ForwardModel.jacobian`,
central differences) and the covariance C = Sigma_lambda / R of the DEM mean (shrunk, as in
:mod:`compare.stats.consistency`) give the Fisher matrix F = J^T C^-1 J. Per parameter:

* conditional SD 1/sqrt(F_kk): the smallest change of that parameter alone, the others
  known, that moves the prediction by one standard error in the Fisher metric;
* marginal SD sqrt((F^-1)_kk): the same with the other four free (what a fit can tell);
* correlations of F^-1.

Like the inversion's Fisher errors these use a covariance estimated from R repeats and are
optimistic (:mod:`compare.stats.inversion`); they rank what the experiment constrains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compare.stats.consistency import whitener
from compare.stats.forward import PARAMS


@dataclass
class Sensitivity:
    names: tuple
    theta: np.ndarray
    J: np.ndarray            # (m, n_params)
    F: np.ndarray
    conditional_sd: np.ndarray
    marginal_sd: np.ndarray
    corr: np.ndarray
    n_solves: int = 0

    def as_dict(self) -> dict:
        return {n: {"value": float(self.theta[k]),
                    "conditional_sd": float(self.conditional_sd[k]),
                    "marginal_sd": float(self.marginal_sd[k])}
                for k, n in enumerate(self.names)} | {"corr": self.corr.tolist()}


def sensitivity(data, model, theta=None, J=None) -> Sensitivity:
    theta = model.theta() if theta is None else np.asarray(theta, float)
    n0 = model.n_solves
    J = model.jacobian(theta) if J is None else J
    W = whitener(data.flat())
    A = W.matrix(J)
    F = A.T @ A
    cov = np.linalg.pinv(F)
    msd = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(msd, msd)
        csd = 1.0 / np.sqrt(np.diag(F))
    return Sensitivity(tuple(model.names), theta, J, F, csd, msd, corr,
                       model.n_solves - n0)


def markdown(s: Sensitivity) -> list[str]:
    rows = ["| parameter | value | smallest detectable change, others known (1 SD) | "
            "same, others fitted (1 SD) | relative (others fitted) |", "|---|---|---|---|---|"]
    for k, n in enumerate(s.names):
        rel = s.marginal_sd[k] / abs(s.theta[k]) if s.theta[k] else float("nan")
        rows.append(f"| {n} | {s.theta[k]:.4g} | {s.conditional_sd[k]:.3g} | "
                    f"{s.marginal_sd[k]:.3g} | {100 * rel:.1f} % |")
    rows += ["", "Correlations (others fitted):", "",
             "| | " + " | ".join(s.names) + " |", "|---|" + "---|" * len(s.names)]
    for k, n in enumerate(s.names):
        rows.append(f"| {n} | " + " | ".join(f"{s.corr[k, j]:+.2f}" for j in
                                             range(len(s.names))) + " |")
    return rows


def figure(s: Sensitivity, data, path) -> None:
    """Per parameter: the change of each field's prediction (over z, at each compared time)
    for a change of one conditional SD, in units of the DEM mean's standard error; and the
    marginal SDs relative to the values."""
    import matplotlib.pyplot as plt

    from icidr.provenance import atomic_path

    nf, nt, nb = data.Y.shape[1:]
    se = data.Y.std(axis=0, ddof=1) / np.sqrt(data.n)
    fig, ax = plt.subplots(1, len(s.names) + 1, figsize=(3.2 * (len(s.names) + 1), 3.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, n in enumerate(s.names):
        d = (s.J[:, k] * s.conditional_sd[k]).reshape(nf, nt, nb)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(se > 0, d / se, 0.0)
        for f, (name, ls) in enumerate(zip(data.fields, ("-", "--", ":"))):
            for i in range(nt):
                ax[k].plot(q[f, i], data.z, ls, color=colors[i % len(colors)], lw=0.9,
                           label=f"{name}" if i == 0 else None)
        ax[k].set(title=f"{n} + 1 SD ({s.conditional_sd[k]:.2g})",
                  xlabel="change / SE of DEM mean", ylabel="z" if k == 0 else "")
        if k == 0:
            ax[k].legend(fontsize=7)
    rel = 100 * s.marginal_sd / np.abs(s.theta)
    ax[-1].bar(range(len(s.names)), rel)
    ax[-1].set_yscale("log")
    ax[-1].set_xticks(range(len(s.names)), s.names)
    ax[-1].set(title="marginal SD / value (%)")
    fig.suptitle("What Figure 8 constrains: sensitivity of the iCIDR bins to the material "
                 "(colours: output times)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


__all__ = ["PARAMS", "Sensitivity", "figure", "markdown", "sensitivity"]
