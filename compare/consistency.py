"""Is the DEM ensemble consistent with a continuum prediction? A test that can say no.

Data: ``R`` independent DEM repeats, each a vector ``y_r`` of ``m`` bin values (fields phi,
u, w at the compared times t > 0 and the DEM bins); prediction ``mu`` (the iCIDR bin
averages at the same times and bins). Under the null hypothesis "the DEM mean is ``mu``",
the deviations ``e_r = y_r - mu`` are independent with mean zero.

**Covariance (regularised).** 10 repeats give a sample covariance ``S`` of rank <= R - 1
for ~315 values, so it cannot be inverted. We shrink the sample *correlations* towards zero
with the Schaefer & Strimmer (2005, target "D") optimal intensity ``lambda`` (estimated from
the same repeats, in closed form):

    Sigma_lambda = lambda D + (1 - lambda) S,     D = diag(S).

It is inverted with the Woodbury identity (rank R - 1 update of a diagonal), never
densely. ``Sigma_lambda / R`` is the covariance of the DEM mean used by the statistic, the
Fisher matrix (:mod:`compare.sensitivity`) and the inversion (:mod:`compare.invert`).

**Statistic.** ``T = R ebar^T Sigma_lambda^-1 ebar``: a shrinkage Hotelling statistic. At
lambda = 1 it is the naive sum of squared residuals in standard-error units, sum t_i^2; as
lambda -> 0 it approaches Hotelling's T^2.

**Null distribution: sign flips of the repeats.** Under the null each ``e_r`` is symmetric
about zero (a bin average of many grains), so flipping the sign of any subset of repeats
leaves the joint distribution unchanged. ``T`` is recomputed -- covariance, lambda and all --
for each of the 2^R sign patterns (all of them for R <= 14, else a random sample), and
``p = #{T_flip >= T_obs} / #patterns``. The test is exact for any correlation between bins,
fields and times (they are carried along within each repeat), whatever lambda turns out to
be. Its smallest p-value is 2 / 2^R (the all-flipped pattern gives the same T), so a
verdict at ``alpha`` needs 2^(R-1) >= 1/alpha (R >= 8 at alpha = 0.01) besides
``compare.min_repeats``; below that the verdict is "too few repeats".
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

CONSISTENT, INCONSISTENT, TOO_FEW = "consistent", "inconsistent", "too few repeats"
MAX_EXACT_REPEATS = 14
N_RANDOM_FLIPS = 8192


def shrinkage_lambda(X: np.ndarray) -> np.ndarray:
    """Schaefer-Strimmer optimal shrinkage of correlations towards 0 (target D).

    ``X``: standardised centred data ``(..., R, m)`` (each column has sum of squares R - 1).
    lambda* = sum_{i!=j} Var(r_ij) / sum_{i!=j} r_ij^2, clipped to [0, 1]; computed through
    the R x R Gram matrix (O(R^2 m)), never the m x m correlation matrix.
    """
    R, m = X.shape[-2], X.shape[-1]
    G = X @ np.swapaxes(X, -1, -2)                          # (..., R, R)
    g2 = np.sum(G * G, axis=(-1, -2))                        # ||G||_F^2 = sum_ij (X^T X)_ij^2
    x2 = X * X
    colsq = x2.sum(axis=-2)                                  # (..., m) = R - 1 (or 0)
    diag_r = np.sum(colsq * colsq, axis=-1)
    sum_r2 = (g2 - diag_r) / (R - 1) ** 2                    # sum_{i != j} r_ij^2
    # sum_{i != j} sum_r (w_rij - wbar_ij)^2, w_rij = X_ri X_rj
    sum_w2 = np.sum(np.diagonal(G, axis1=-2, axis2=-1) ** 2, axis=-1) - np.sum(x2 * x2,
                                                                               axis=(-1, -2))
    sum_wbar2 = (g2 - diag_r) / R
    var_r = R / (R - 1) ** 3 * (sum_w2 - sum_wbar2)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(sum_r2 > 0, var_r / sum_r2, 1.0)
    return np.clip(lam, 0.0, 1.0)


def _standardise(Z: np.ndarray):
    """Centre ``Z`` (..., R, m) over repeats; -> (mean, std (ddof 1), standardised X)."""
    R = Z.shape[-2]
    zbar = Z.mean(axis=-2)
    Xc = Z - zbar[..., None, :]
    s = np.sqrt(np.sum(Xc * Xc, axis=-2) / (R - 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        X = np.where(s[..., None, :] > 0, Xc / s[..., None, :], 0.0)
    return zbar, s, X


LAMBDA_FLOOR = 1e-3  # keeps Sigma_lambda invertible when the estimate is 0


def hotelling_shrunk(Z: np.ndarray, lam=None):
    """``T = R zbar^T Sigma_lambda^-1 zbar`` of deviations ``Z`` (..., R, m); -> (T, lambda).

    Woodbury: with q = zbar/s and c = (1 - lambda)/(R - 1),
    T = (R/lambda) [q.q - (Xq)^T (lambda/c I + X X^T)^-1 (Xq)].
    """
    R = Z.shape[-2]
    zbar, s, X = _standardise(Z)
    if lam is None:
        lam = shrinkage_lambda(X)
    lam = np.maximum(np.asarray(lam, float), LAMBDA_FLOOR)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.where(s > 0, zbar / s, 0.0)
    qq = np.sum(q * q, axis=-1)
    Xq = np.einsum("...rm,...m->...r", X, q)
    G = X @ np.swapaxes(X, -1, -2)
    c = (1.0 - lam) / (R - 1)
    ok = c > 0
    ratio = np.where(ok, lam / np.where(ok, c, 1.0), 1.0)
    A = G + np.asarray(ratio)[..., None, None] * np.eye(R)
    sol = np.linalg.solve(A, Xq[..., None])[..., 0]
    corr = np.where(ok, np.sum(Xq * sol, axis=-1), 0.0)
    return R / lam * (qq - corr), lam


def naive_chi2(Z: np.ndarray) -> float:
    """sum over values of (mean / (std/sqrt(R)))^2: the statistic at lambda = 1."""
    return float(hotelling_shrunk(np.asarray(Z, float), lam=1.0)[0])


def sign_patterns(R: int, rng=None) -> np.ndarray:
    """All 2^R sign patterns (R <= MAX_EXACT_REPEATS), else the identity plus a random
    sample; the identity (no flip) is row 0."""
    if R <= MAX_EXACT_REPEATS:
        eps = np.array(list(itertools.product((1.0, -1.0), repeat=R)))
    else:
        rng = np.random.default_rng(rng)
        eps = rng.choice((1.0, -1.0), size=(N_RANDOM_FLIPS, R))
        eps[0] = 1.0
    return eps


@dataclass
class Consistency:
    """Result of :func:`consistency_test`."""

    statistic: float          # T of the data
    p_value: float
    alpha: float
    verdict: str              # consistent | inconsistent | too few repeats
    n_repeats: int
    n_values: int
    shrinkage: float          # lambda of the data
    naive_chi2_per_value: float  # sum t_i^2 / m (expected (R-1)/(R-3) under the null)
    n_patterns: int
    reason: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def min_p_value(R: int) -> float:
    """Smallest attainable sign-flip p-value with R repeats (exact enumeration)."""
    return 2.0 / 2 ** R if R <= MAX_EXACT_REPEATS else 1.0 / N_RANDOM_FLIPS


def consistency_test(E: np.ndarray, *, alpha: float = 0.01, min_repeats: int = 8,
                     rng=0, chunk: int = 1024) -> Consistency:
    """Sign-flip test of "the mean of the rows of ``E`` (R, m) is zero" (module doc).

    ``E``: per-repeat deviations DEM - prediction, masked values removed (columns with zero
    variance over repeats carry no information and are dropped).
    """
    E = np.asarray(E, float)
    R, m = E.shape
    keep = np.std(E, axis=0) > 0
    E = E[:, keep]
    m = E.shape[1]
    if R < 3:  # (before the statistic: its shrinkage divides by R - 1)
        return Consistency(float("nan"), float("nan"), alpha, TOO_FEW, R, m, float("nan"),
                           float("nan"), 0, f"{R} repeat(s): no covariance")
    t_obs, lam = hotelling_shrunk(E)
    chi = naive_chi2(E) / max(m, 1)
    eps = sign_patterns(R, rng)
    Ts = np.concatenate([hotelling_shrunk(eps[i:i + chunk, :, None] * E[None])[0]
                         for i in range(0, len(eps), chunk)])
    # ties within round-off count as >= (the global flip gives the identical T)
    p = float(np.mean(Ts >= t_obs * (1 - 1e-10)))
    reason = ""
    if R < min_repeats:
        verdict, reason = TOO_FEW, f"{R} repeats < compare.min_repeats = {min_repeats}"
    elif min_p_value(R) > alpha:
        verdict, reason = TOO_FEW, (f"with {R} repeats the smallest sign-flip p-value is "
                                    f"{min_p_value(R):.3g} > alpha = {alpha:g}")
    else:
        verdict = CONSISTENT if p > alpha else INCONSISTENT
    return Consistency(float(t_obs), p, alpha, verdict, R, m, float(lam), float(chi),
                       len(eps), reason)


def bootstrap_statistic(Y: np.ndarray, predictions, n_boot: int = 400, rng=1) -> np.ndarray:
    """Bootstrap spread of T: (n_boot, n_predictions) values of ``||W(ybar_b - mu)||^2`` over
    resamplings of the repeats ``Y`` (R, m) with replacement, for each prediction ``mu``
    (m,) on the same resamples (so differences are paired).

    ``W`` (the shrunk covariance of the mean) is that of all repeats, held fixed: a resample
    with repeated rows would otherwise re-estimate the covariance from fewer distinct repeats.
    """
    Y = np.asarray(Y, float)
    W = whitener(Y)
    rng = np.random.default_rng(rng)
    R = Y.shape[0]
    out = np.empty((n_boot, len(predictions)))
    for b in range(n_boot):
        yb = Y[rng.integers(0, R, size=R)].mean(axis=0)
        for k, mu in enumerate(predictions):
            v = W(yb - np.asarray(mu, float))
            out[b, k] = v @ v
    return out


def shrunk_covariance(Y: np.ndarray):
    """``Sigma_lambda`` of the repeats ``Y`` (R, m) in factored form: (s, X, lambda) with
    Sigma_lambda = diag(s) [lambda I + (1 - lambda) X^T X/(R - 1)] diag(s)."""
    Y = np.asarray(Y, float)
    _, s, X = _standardise(Y)
    lam = max(float(shrinkage_lambda(X)), LAMBDA_FLOOR)
    return s, X, lam


def whitener(Y: np.ndarray, *, of_mean: bool = True, s_floor: float = 0.0):
    """A function ``W(v)`` with ``W(v).W(v) = v^T C^-1 v``, C = Sigma_lambda (/R for the
    mean): the residual map of a generalised least-squares fit with the shrunk covariance.

    Built from the eigen-decomposition of the R x R core, so applying it costs O(R m).
    Columns with zero variance get the standard deviation ``s_floor`` (default: weight 0).
    """
    s, X, lam = shrunk_covariance(Y)
    R = X.shape[0]
    s = np.where(s > 0, s, s_floor if s_floor > 0 else np.inf)  # no variance: no weight
    if of_mean:
        s = s / np.sqrt(R)
    c = (1.0 - lam) / (R - 1)
    # M = lambda I + c X^T X = lambda (I - P) + sum_k (lambda + c d_k) v_k v_k^T
    U, d, Vt = np.linalg.svd(X, full_matrices=False)      # X = U diag(d) Vt
    ev = lam + c * d * d
    scale = 1.0 / np.sqrt(ev) - 1.0 / np.sqrt(lam)

    def W(v):
        q = v / s
        proj = Vt @ q
        return q / np.sqrt(lam) + Vt.T @ (scale * proj)

    def W_matrix(J):
        Q = J / s[:, None]
        proj = Vt @ Q
        return Q / np.sqrt(lam) + Vt.T @ (scale[:, None] * proj)

    W.matrix = W_matrix
    W.lam = lam
    return W
