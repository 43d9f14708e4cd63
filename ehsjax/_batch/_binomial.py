"""Binomial statements of a fixed design's violation probability: the exact one-sided
(Clopper-Pearson) bounds, the sample size they need, and the sentence that says them.

`k ~ Binomial(N, p)` violations among `N` independent draws of a design fixed before
sampling; `eps_k` is the smallest `eps` with `P[Binomial(N, eps) <= k] <= beta`, so
`P[p > eps_k] <= beta` (the scenario bound with zero decision variables; see
`ehsjax._batch._scenario` for the certificate that uses it).
"""

from __future__ import annotations

import math

import numpy as np

from .._core._validate import check_integer, check_probability

_BISECT_ITERATIONS = 200


def binomial_cdf(k: int, n: int, p: float) -> float:
    """`P[Binomial(n, p) <= k]`, summed in log space (exact to rounding for any `n`)."""
    k, n = int(k), int(n)
    if k < 0:
        return 0.0
    if k >= n or p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0
    i = np.arange(k + 1, dtype=np.float64)
    lg = np.vectorize(math.lgamma)
    logpmf = (math.lgamma(n + 1) - lg(i + 1) - lg(n - i + 1) + i * math.log(p) + (n - i) * math.log1p(-p))
    top = float(np.max(logpmf))
    return float(min(1.0, math.exp(top) * np.sum(np.exp(logpmf - top))))


def violation_bound(n_samples: int, n_violations: int, beta: float) -> float:
    """The exact upper confidence bound `eps_k` on the violation probability: the
    smallest `eps` with `P[Binomial(N, eps) <= k] <= beta` (one-sided Clopper-Pearson;
    the scenario bound for a fixed design). `1 - beta^(1/N)` for `k = 0`; `1` for `k = N`."""
    n = check_integer("n_samples", n_samples, minimum=1)
    k = check_integer("n_violations", n_violations)
    beta = check_probability("beta", beta)
    if k > n:
        raise ValueError(f"n_violations={k} exceeds n_samples={n}")
    if k == n:
        return 1.0
    if k == 0:
        return -math.expm1(math.log(beta) / n)
    lo, hi = 0.0, 1.0  # cdf(lo) > beta >= cdf(hi)
    for _ in range(_BISECT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if binomial_cdf(k, n, mid) <= beta:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-15 * hi:
            break
    return hi


def violation_lower_bound(n_samples: int, n_violations: int, beta: float) -> float:
    """The exact lower confidence bound: the largest `eps` with
    `P[Binomial(N, eps) >= k] <= beta` (0 for `k = 0`). With confidence `>= 1 - beta`
    the violation probability is at least this: the spec is refuted on a set of
    plants of at least this probability."""
    n = check_integer("n_samples", n_samples, minimum=1)
    k = check_integer("n_violations", n_violations)
    beta = check_probability("beta", beta)
    if k > n:
        raise ValueError(f"n_violations={k} exceeds n_samples={n}")
    if k == 0:
        return 0.0
    if k == n:
        return math.exp(math.log(beta) / n)
    lo, hi = 0.0, 1.0  # 1 - cdf(k - 1, lo) <= beta < 1 - cdf(k - 1, hi)
    for _ in range(_BISECT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if 1.0 - binomial_cdf(k - 1, n, mid) <= beta:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return lo


def scenario_sample_size(epsilon: float, beta: float, n_violations: int = 0) -> int:
    """The smallest `N` such that `k = n_violations` violations among `N` samples
    still give "violation probability <= epsilon with confidence >= 1 - beta":
    the smallest `N` with `P[Binomial(N, epsilon) <= k] <= beta`.
    For `k = 0`: `ceil(ln(1/beta) / ln(1/(1 - epsilon)))` (688 at 1%, 1e-3)."""
    epsilon = check_probability("epsilon", epsilon)
    beta = check_probability("beta", beta)
    k = check_integer("n_violations", n_violations)
    n = max(1, math.ceil(math.log(beta) / math.log1p(-epsilon)))
    # Correct the closed form's rounding either way (it is exact only up to floating point).
    while n > 1 and (n - 1) * math.log1p(-epsilon) <= math.log(beta):
        n -= 1
    while n * math.log1p(-epsilon) > math.log(beta):
        n += 1
    if k == 0:
        return n
    lo, hi = max(n, k + 1), max(n, k + 1)
    while binomial_cdf(k, hi, epsilon) > beta:
        lo, hi = hi, 2 * hi
    while lo < hi:  # smallest hi with cdf <= beta (the cdf falls with N at fixed eps, k)
        mid = (lo + hi) // 2
        if binomial_cdf(k, mid, epsilon) <= beta:
            hi = mid
        else:
            lo = mid + 1
    return hi


def statement(n_samples: int, n_violations: int, epsilon: float, beta: float) -> tuple[str, float, bool]:
    """`(one sentence, eps_k, whether the requested (epsilon, beta) statement holds)`."""
    eps_k = violation_bound(n_samples, n_violations, beta)
    met = eps_k <= epsilon
    conf = f"{1 - beta:.6g}"
    if n_violations == 0:
        if met:
            text = (f"No violation in N = {n_samples} i.i.d. samples: with confidence >= {conf}, a plant drawn "
                    f"from the box violates the spec with probability <= {epsilon:.4g} "
                    f"(achieved bound {eps_k:.4g}; valid since N >= {scenario_sample_size(epsilon, beta)}).")
        else:
            text = (f"No violation in N = {n_samples} i.i.d. samples, too few for the requested epsilon "
                    f"{epsilon:.4g} (needs N >= {scenario_sample_size(epsilon, beta)}): with confidence >= "
                    f"{conf} the violation probability is <= {eps_k:.4g}.")
    else:
        low = violation_lower_bound(n_samples, n_violations, beta)
        text = (f"{n_violations} of N = {n_samples} samples violate the spec (counterexamples: it does not hold "
                f"over the whole box): with confidence >= {conf} the violation probability is <= {eps_k:.4g} "
                f"and >= {low:.4g}; the requested epsilon {epsilon:.4g} is "
                f"{'met' if met else 'NOT met'}.")
    return text, eps_k, met
