"""The statistical verdict of a transient comparison, for one or several iCIDR materials.

Shared by ``icidr validate``, ``icidr invert`` and ``icidr loop``: for each prediction the
test of :mod:`compare.consistency` (statistic T, sign-flip p-value, verdict at
``compare.alpha``, "too few repeats" below ``compare.min_repeats``), the bootstrap spread of
T (paired over predictions), and the residuals DEM mean - iCIDR in units of their standard
error (std/sqrt(R)) per field and time.
"""

from __future__ import annotations

import numpy as np

from compare.consistency import bootstrap_statistic, consistency_test

N_BOOT = 400


def residual_table(data, mu) -> dict:
    """Per field and compared time: max over bins of |t| and the mean of t^2, where
    t = (DEM mean - iCIDR)/(std/sqrt(R)) per bin."""
    ybar = data.mean()
    se = data.Y.std(axis=0, ddof=1) / np.sqrt(data.n)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, (ybar - np.asarray(mu).reshape(ybar.shape)) / se, np.nan)
    return {"t": data.t.tolist(),
            "max_abs": {f: np.nanmax(np.abs(t[k]), axis=1).tolist()
                        for k, f in enumerate(data.fields)},
            "mean_sq": {f: np.nanmean(t[k] ** 2, axis=1).tolist()
                        for k, f in enumerate(data.fields)},
            "t_values": t}


def compare_materials(data, predictions: dict, case, *, n_boot: int = N_BOOT) -> dict:
    """{label: result dict} for predictions {label: (n_fields, nt, nb) or flat}."""
    labels = list(predictions)
    mus = [np.asarray(predictions[k], float).ravel() for k in labels]
    Y = data.flat()
    boot = bootstrap_statistic(Y, mus, n_boot) if data.n >= 3 else None
    out = {}
    first = labels[0]
    for k, lab in enumerate(labels):
        c = consistency_test(Y - mus[k][None], alpha=case.compare.alpha,
                             min_repeats=case.compare.min_repeats)
        r = c.as_dict()
        if boot is not None:
            r["statistic_bootstrap_sd"] = float(np.std(boot[:, k], ddof=1))
            r[f"minus_{first}_bootstrap_sd"] = float(np.std(boot[:, k] - boot[:, 0], ddof=1))
        res = residual_table(data, mus[k])
        r["residuals_se"] = {"t": res["t"], "max_abs": res["max_abs"],
                             "mean_sq": res["mean_sq"]}
        r["per_field"] = per_field(data, mus[k], case)
        out[lab] = r
    return out


def per_field(data, mu, case) -> dict:
    """The same test on each field's values alone (a diagnostic of which field departs; the
    verdict is the joint test, these are not corrected for being three)."""
    E = data.Y - np.asarray(mu, float).reshape(data.Y.shape[1:])[None]
    out = {}
    for k, f in enumerate(data.fields):
        c = consistency_test(E[:, k].reshape(data.n, -1), alpha=case.compare.alpha,
                             min_repeats=case.compare.min_repeats)
        out[f] = {"statistic": c.statistic, "p_value": c.p_value, "verdict": c.verdict,
                  "n_values": c.n_values, "naive_chi2_per_value": c.naive_chi2_per_value}
    return out


def per_field_markdown(result: dict) -> list[str]:
    rows = ["Each field alone (diagnostic, same test; not corrected for three tests):", "",
            "| field | values | T | mean t^2 | p-value | verdict |", "|---|---|---|---|---|---|"]
    for f, r in result["per_field"].items():
        rows.append(f"| {f} | {r['n_values']} | {r['statistic']:.1f} | "
                    f"{r['naive_chi2_per_value']:.2f} | {r['p_value']:.4f} | {r['verdict']} |")
    return rows


def residual_markdown(result: dict, fields=("phi", "u", "w")) -> list[str]:
    res = result["residuals_se"]
    rows = ["| t | " + " | ".join(f"{f} max abs(t) | {f} mean t^2" for f in fields) + " |",
            "|---|" + "---|---|" * len(fields)]
    for i, t in enumerate(res["t"]):
        rows.append(f"| {t:g} | " + " | ".join(f"{res['max_abs'][f][i]:.1f} | "
                                               f"{res['mean_sq'][f][i]:.1f}"
                                               for f in fields) + " |")
    return rows


def explanation(result: dict) -> list[str]:
    R = result["n_repeats"]
    if not result["n_patterns"]:
        return [f"No statistical test with {R} repeat(s): {result.get('reason', '')}."]
    return [f"Statistic: T = R ebar^T Sigma_lambda^-1 ebar over the {result['n_values']} values "
            "(phi, u, w at the DEM times t > 0 and the DEM bins; t = 0 is the imposed field), "
            "ebar = DEM mean - iCIDR bin average, Sigma_lambda the repeats' sample covariance "
            "with its correlations shrunk towards 0 (Schaefer-Strimmer, lambda = "
            f"{result['shrinkage']:.3f}; lambda = 1 would be the naive sum of t^2). Null "
            f"distribution: all {result['n_patterns']} sign flips of the {R} repeats' deviations "
            "(exact for independent repeats with symmetric noise, whatever the correlations "
            "between bins and times); the smallest attainable p-value is "
            f"{2 / result['n_patterns']:.4f}. Bootstrap SD: {N_BOOT} resamplings of the "
            "repeats with the covariance held fixed, paired across materials. 'mean t^2' is "
            "the naive chi^2 per value, (R - 1)/(R - 3) = "
            f"{(R - 1) / (R - 3) if R > 3 else float('nan'):.2f} in expectation under the null."]
