"""The binomial statements of the scenario approach (ehsjax/_batch/_binomial.py): sample
sizes, violation bounds and their sentences, checked against hand-computed values."""

import pytest

import ehsjax
from ehsjax._batch._binomial import binomial_cdf, statement, violation_lower_bound


def test_sample_size_matches_the_closed_form():
    # N = ceil(ln(1/beta) / ln(1/(1 - eps))): ln(1000) / -ln(0.99) = 687.3 -> 688.
    assert ehsjax.scenario_sample_size(0.01, 1e-3) == 688
    assert 0.99**688 <= 1e-3 < 0.99**687
    # ln(100) / -ln(0.95) = 89.8 -> 90; ln(20) / -ln(0.9) = 28.4 -> 29.
    assert ehsjax.scenario_sample_size(0.05, 0.01) == 90
    assert ehsjax.scenario_sample_size(0.1, 0.05) == 29


def test_sample_size_with_allowed_violations_by_hand():
    # k = 1: the smallest N with (1 - e)^N + N e (1 - e)^(N - 1) <= beta.
    def cdf1(n, e):
        return (1 - e) ** n + n * e * (1 - e) ** (n - 1)

    n = ehsjax.scenario_sample_size(0.01, 1e-3, 1)
    assert cdf1(n, 0.01) <= 1e-3 < cdf1(n - 1, 0.01)
    assert n == 920
    assert binomial_cdf(1, n, 0.01) == pytest.approx(cdf1(n, 0.01), rel=1e-12)


def test_violation_bounds_by_hand():
    # k = 0: eps_0 = 1 - beta^(1/N).
    assert ehsjax.violation_bound(688, 0, 1e-3) == pytest.approx(1 - 1e-3 ** (1 / 688), rel=1e-14)
    assert ehsjax.violation_bound(688, 0, 1e-3) <= 0.01
    # k = 1: at eps_1, P[Bin(N, eps_1) <= 1] = beta, by the hand formula.
    e1 = ehsjax.violation_bound(688, 1, 1e-3)
    assert (1 - e1) ** 688 + 688 * e1 * (1 - e1) ** 687 == pytest.approx(1e-3, rel=1e-9)
    assert 0.01 < e1 < 0.02
    # k = N: vacuous upper bound; the lower bound is beta^(1/N).
    assert ehsjax.violation_bound(10, 10, 0.05) == 1.0
    assert violation_lower_bound(10, 10, 0.05) == pytest.approx(0.05 ** 0.1, rel=1e-14)
    # Lower bound for k = 1: P[Bin(N, e) >= 1] = 1 - (1 - e)^N = beta.
    lo = violation_lower_bound(50, 1, 0.1)
    assert 1 - (1 - lo) ** 50 == pytest.approx(0.1, rel=1e-9)
    assert violation_lower_bound(50, 0, 0.1) == 0.0


def test_statement_sentences():
    text, eps, met = statement(688, 0, 0.01, 1e-3)
    assert met and eps <= 0.01 and "probability <= 0.01" in text and "0.999" in text
    text, eps, met = statement(100, 0, 0.01, 1e-3)
    assert not met and "688" in text
    text, eps, met = statement(688, 3, 0.01, 1e-3)
    assert not met and "3 of N = 688" in text and "NOT met" in text


@pytest.mark.parametrize("kwargs", [dict(epsilon=0.0, beta=0.1), dict(epsilon=1.0, beta=0.1),
                                    dict(epsilon=0.1, beta=1.5), dict(epsilon=float("nan"), beta=0.1)])
def test_bad_probabilities_raise(kwargs):
    with pytest.raises(ValueError, match="epsilon|beta"):
        ehsjax.scenario_sample_size(**kwargs)
