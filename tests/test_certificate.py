"""Tests of the stability certificate (72), (69)-(71): `ehsjax._certificate`."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl

import ehsjax  # noqa: F401  (first: enables float64)
from ehsjax import ChainPlant, Proposed, ehs_preset, paper_proposed
from ehsjax._app._certificate_table import format_certificate as format_table
from ehsjax._certificate import (
    Certificate,
    certify,
    lyapunov_solve,
    margins,
    settling_time_bound,
    ultimate_bound,
)
from ehsjax._certificate._best_q import search_observer_q
from ehsjax._core._observer import observer_matrix

IOTA = 0.6


def _obs_numpy(l_coeff, delta, sigma, g, Q, omega, iota=IOTA):
    """Observer margin of (72) computed independently with numpy/scipy."""
    l_coeff = np.asarray(l_coeff, float)
    n = len(l_coeff)
    A = np.zeros((n, n))
    A[:, 0] = -l_coeff * delta ** np.arange(1, n + 1)
    A[np.arange(n - 1), np.arange(1, n)] = sigma * np.asarray(g, float)
    P = sl.solve_continuous_lyapunov(A.T, -Q)
    wbar, gbar = max(omega), max(g)
    K = wbar**2 * (2 + gbar**2) + wbar**4
    return np.linalg.eigvalsh(Q)[0] / sigma - (2 + iota) * np.linalg.norm(P, 2) ** 2 - K


def _m(
    kappa,
    omega,
    lam,
    l_coeff=(2.0, 1.0),
    delta=1.0,
    sigma=1.0,
    g=(1.0,),
    Q_chol=None,
    eta=None,
    gamma=None,
    iota=(3, 5),
):
    n = len(kappa)
    eta = np.ones(n) if eta is None else eta
    gamma = np.ones(n) if gamma is None else gamma
    return margins(
        jnp.asarray(kappa, float),
        jnp.asarray(eta, float),
        iota,
        jnp.asarray(gamma, float),
        jnp.asarray(lam, float),
        jnp.asarray(omega, float),
        jnp.asarray(l_coeff, float),
        delta,
        sigma,
        jnp.asarray(g, float),
        Q_chol=Q_chol,
    )


# --- Lyapunov


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_lyapunov_residual_random_hurwitz(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        A = rng.normal(size=(n, n)) * rng.uniform(0.1, 10.0)
        A = A - (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 2.0)) * np.eye(n)
        L = np.tril(rng.normal(size=(n, n)))
        Q = L @ L.T + 0.1 * np.eye(n)
        P = np.asarray(lyapunov_solve(jnp.asarray(A), jnp.asarray(Q)))
        res = A.T @ P + P @ A + Q
        assert np.linalg.norm(res) <= 1e-10 * (
            np.linalg.norm(A) * np.linalg.norm(P) + np.linalg.norm(Q)
        )
        np.testing.assert_allclose(
            P, sl.solve_continuous_lyapunov(A.T, -Q), rtol=1e-8, atol=1e-12
        )
        assert np.all(np.linalg.eigvalsh(P) > 0)


# --- hand cases


def test_order2_hand_margins():
    # A = [[-2, 1], [-1, 0]]: P(Q=I) = [[1/2, -1/2], [-1/2, 3/2]], ||P|| = 1 + 1/sqrt(2)
    m = _m(kappa=(2.0, 0.5), omega=(5.0, 3.0), lam=(1.0, 0.5))
    np.testing.assert_allclose(m["omega"], [2.4, -1.6], atol=1e-12)
    np.testing.assert_allclose(m["lambda"], [0.4, 0.2], atol=1e-12)
    np.testing.assert_allclose(m["kappa"], [2.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(m["kappa_iota"], [2.4, -0.6], atol=1e-12)
    np.testing.assert_allclose(m["P"], [[0.5, -0.5], [-0.5, 1.5]], atol=1e-12)
    pn2 = (1 + 1 / math.sqrt(2)) ** 2  # = 1.5 + sqrt(2)
    K = 25 * (2 + 1) + 625
    np.testing.assert_allclose(float(m["observer"]), 1 - 2.6 * pn2 - K, rtol=1e-12)
    assert bool(m["hurwitz"])
    # holds by a known margin: omega = 0 (K = 0), Q = 0.1 I
    m = _m(
        kappa=(2.0, 0.5),
        omega=(0.0, 0.0),
        lam=(1.0, 0.5),
        Q_chol=math.sqrt(0.1) * np.eye(2),
    )
    np.testing.assert_allclose(float(m["observer"]), 0.1 - 2.6 * 0.01 * pn2, rtol=1e-12)
    assert float(m["observer"]) > 0.024
    # Gamma1 / Gamma2 of (69) from the same margins
    np.testing.assert_allclose(
        float(m["Gamma1"]), -7.6, rtol=1e-12
    )  # omega entry, omega = 0
    np.testing.assert_allclose(
        float(m["Gamma2"]), min(2**0.8, 2**0.8, 0.5 / 2**0.2), rtol=1e-12
    )


def test_order3_hand_margins():
    m = _m(
        kappa=(1.5, 1.2, 0.9),
        omega=(4.0, 3.7, 3.9),
        lam=(0.1, 0.2, 0.0),
        l_coeff=(3.0, 3.0, 1.0),
        delta=2.0,
        sigma=1.0,
        g=(1.0, 0.5),
    )
    np.testing.assert_allclose(m["omega"], [0.4, -0.2, 0.2], atol=1e-12)
    np.testing.assert_allclose(m["lambda"], [0.04, 0.08, 0.0], atol=1e-12)
    np.testing.assert_allclose(m["kappa"], [1.0, 0.4, -0.2], atol=1e-12)
    np.testing.assert_allclose(m["kappa_iota"], [1.4, 0.8, 0.2], atol=1e-12)
    holds = {
        k: np.asarray(m[k]) > 0 for k in ("omega", "lambda", "kappa", "kappa_iota")
    }
    assert holds["omega"].tolist() == [True, False, True]
    assert holds["lambda"].tolist() == [True, True, False]
    assert holds["kappa"].tolist() == [True, True, False]
    assert holds["kappa_iota"].tolist() == [True, True, True]
    K = 16 * (2 + 1) + 256
    np.testing.assert_allclose(float(m["omega_term"]), K)
    assert float(m["observer"]) < 0


def test_observer_margin_matches_scipy():
    rng = np.random.default_rng(0)
    for sigma in (0.7, 1.0, 3.0):
        L = np.tril(rng.normal(size=(3, 3))) + 2 * np.eye(3)
        omega, g, l_coeff, delta = (0.5, 1.2, 0.9), (1.0, 0.5), (3.0, 3.0, 1.0), 2.0
        m = _m(
            kappa=(2, 2, 2),
            omega=omega,
            lam=(1, 1, 1),
            l_coeff=l_coeff,
            delta=delta,
            sigma=sigma,
            g=g,
            Q_chol=L,
        )
        ref = _obs_numpy(l_coeff, delta, sigma, g, L @ L.T, omega)
        np.testing.assert_allclose(float(m["observer"]), ref, rtol=1e-10)
        np.testing.assert_allclose(
            float(m["P_norm"]),
            np.linalg.norm(
                sl.solve_continuous_lyapunov(np.asarray(m["A"]).T, -L @ L.T), 2
            ),
            rtol=1e-10,
        )


def test_upper_bounds_hold_for_random_observers():
    rng = np.random.default_rng(1)
    for n in (2, 3, 4):
        for _ in range(10):
            l_coeff = rng.uniform(0.5, 4.0, n)
            g = rng.uniform(0.2, 3.0, n - 1)
            omega = rng.uniform(0.0, 4.0, n)
            L = np.tril(rng.normal(size=(n, n))) * rng.uniform(0.01, 10.0)
            m = _m(
                kappa=np.full(n, 2.0),
                omega=omega,
                lam=np.ones(n),
                l_coeff=l_coeff,
                delta=rng.uniform(0.5, 5.0),
                sigma=rng.uniform(0.3, 3.0),
                g=g,
                Q_chol=L,
            )
            if not bool(m["hurwitz"]):
                continue
            obs = float(m["observer"])
            assert obs <= float(m["observer_upper_bound_spectral"]) + 1e-9 * abs(obs)
            assert obs <= float(m["observer_upper_bound_structural"]) + 1e-9 * abs(obs)


# --- gradients


def test_gradients_match_central_differences():
    L = np.tril(np.array([[1.3, 0, 0], [0.2, 0.9, 0], [-0.1, 0.3, 0.7]]))

    def f(kappa, omega, delta):
        m = margins(
            kappa,
            jnp.ones(3),
            (3, 5),
            jnp.ones(3),
            jnp.full(3, 0.5),
            omega,
            jnp.asarray([3.0, 3.0, 1.0]),
            delta,
            0.8,
            jnp.asarray([1.0, 0.5]),
            Q_chol=L,
        )
        return m

    x = (jnp.asarray([1.5, 2.0, 0.8]), jnp.asarray([0.3, 0.9, 0.6]), jnp.asarray(1.7))
    for name, idx in (
        ("observer", None),
        ("kappa", 2),
        ("kappa_iota", 0),
        ("omega", 1),
    ):

        def scalar(kappa, omega, delta, name=name, idx=idx):
            v = f(kappa, omega, delta)[name]
            return v if idx is None else v[idx]

        grads = jax.grad(scalar, argnums=(0, 1, 2))(*x)
        for a in range(3):
            base = [np.asarray(v, float) for v in x]
            flat = base[a].reshape(-1)
            for j in range(flat.size):
                h = 1e-5 * max(1.0, abs(flat[j]))
                plus = [b.copy() for b in base]
                minus = [b.copy() for b in base]
                plus[a].reshape(-1)[j] += h
                minus[a].reshape(-1)[j] -= h
                fd = (
                    float(scalar(*map(jnp.asarray, plus)))
                    - float(scalar(*map(jnp.asarray, minus)))
                ) / (2 * h)
                ad = float(np.asarray(grads[a]).reshape(-1)[j])
                assert abs(ad - fd) <= 1e-4 * max(abs(fd), 1e-3), (name, a, j, ad, fd)
    # the observer margin really depends on delta and on omega_bar = omega_2 only
    g = jax.grad(lambda o, d: f(x[0], o, d)["observer"], argnums=(0, 1))(x[1], x[2])
    assert abs(float(g[1])) > 1e-6 and float(g[0][0]) == 0.0 and float(g[0][1]) != 0.0


# --- non-Hurwitz


def test_non_hurwitz_is_a_result():
    m = _m(kappa=(2.0, 2.0), omega=(4.0, 4.0), lam=(1.0, 1.0), l_coeff=(-1.0, 1.0))
    assert not bool(m["hurwitz"])
    assert float(m["observer"]) == -np.inf
    assert float(m["spectral_abscissa"]) > 0
    assert np.isfinite(np.asarray(m["P"])).all()
    grad = jax.grad(
        lambda d: _m(
            kappa=(2.0, 2.0),
            omega=(4.0, 4.0),
            lam=(1.0, 1.0),
            l_coeff=(-1.0, 1.0),
            delta=d,
        )["observer"]
    )(1.0)
    assert np.isfinite(float(grad))

    # paper gains, g2 = 20: s^3 + 3d s^2 + 3d^2 s + 20 d^3 is not Hurwitz (needs g2 < 9)
    cert = certify(paper_proposed(), ChainPlant(g=(1.0, 20.0, 1.0)), rescale=True)
    assert isinstance(cert, Certificate)
    assert not cert.hurwitz and not cert.all_hold
    assert max(z.real for z in cert.eigenvalues) > 0
    d = cert.to_dict()
    json.dumps(d, allow_nan=False)
    obs = [c for c in d["conditions"] if c["name"] == "observer"][0]
    assert obs["margin"] is None and obs["holds"] is False
    assert d["Tc_bound"] is None and d["W_bound"] is None and d["Gamma1"] is None
    assert "not Hurwitz" in cert.notes["observer"]


# --- validation


@pytest.mark.parametrize(
    "change, word",
    [
        (dict(kappa=np.ones((2, 2))), "kappa"),
        (dict(kappa=np.ones(1)), "kappa"),
        (dict(omega=np.ones(3)), "omega"),
        (dict(omega=np.array([1.0, np.nan])), "omega"),
        (dict(omega=np.array([1.0, -1.0])), "omega"),
        (dict(eta=np.array([1.0, np.inf])), "eta"),
        (dict(gamma=np.array([-1.0, 1.0])), "gamma"),
        (dict(lam=np.array([np.nan, 1.0])), "lambda"),
        (dict(l_coeff=np.array([np.inf, 1.0])), "l_coeff"),
        (dict(delta=-1.0), "delta"),
        (dict(delta=np.nan), "delta"),
        (dict(sigma=np.inf), "sigma"),
        (dict(sigma=np.ones(2)), "sigma"),
        (dict(g_bar=np.ones(2)), "g_bar"),
        (dict(g_bar=np.zeros(1)), "g_bar"),
        (dict(iota=(2, 5)), "iota"),
        (dict(iota=(1, 3)), "iota"),
        (dict(iota=0.4), "iota"),
        (dict(iota=(5, 5)), "iota"),
        (dict(Q_chol=np.eye(3)), "Q_chol"),
        (dict(Q_chol=np.full((2, 2), np.nan)), "Q_chol"),
    ],
)
def test_bad_inputs_raise(change, word):
    kw = dict(
        kappa=np.ones(2) * 2,
        eta=np.ones(2),
        iota=(3, 5),
        gamma=np.ones(2),
        lam=np.ones(2),
        omega=np.ones(2) * 4,
        l_coeff=np.array([2.0, 1.0]),
        delta=1.0,
        sigma=1.0,
        g_bar=np.ones(1),
        Q_chol=None,
    )
    kw.update(change)
    with pytest.raises(ValueError, match=word):
        margins(**kw)


def test_certify_bad_inputs_raise():
    c, p = paper_proposed(), ehs_preset("paper")
    with pytest.raises(ValueError, match="lambda0"):
        certify(c, p, lambda0=1.5)
    with pytest.raises(ValueError, match="W0"):
        certify(c, p, W0=float("nan"))
    with pytest.raises(ValueError, match="bounds"):
        certify(c, p, bounds={"phi_barr": 1.0})
    with pytest.raises(ValueError, match="phi_bar"):
        certify(c, p, bounds={"phi_bar": [1.0, 2.0]})
    with pytest.raises(ValueError, match="varpi"):
        certify(c, p, bounds={"varpi": [1.0, -2.0]})
    with pytest.raises(ValueError, match="order"):
        certify(c, ChainPlant(g=(1.0, 1.0)))


# --- sigma


def test_sigma_enters_only_through_l_over_sigma():
    L = np.tril(np.array([[1.0, 0, 0], [0.4, 0.8, 0], [0.1, -0.2, 0.5]]))
    base = dict(
        kappa=(2, 2, 2), omega=(0.5, 1.0, 0.7), lam=(1, 1, 1), delta=1.5, g=(1.0, 0.4)
    )
    l_coeff, sigma = np.array([3.0, 3.0, 1.0]), 1.3
    m1 = _m(l_coeff=l_coeff, sigma=sigma, Q_chol=L, **base)
    for t in (0.2, 1.0, 7.0):
        m2 = _m(
            l_coeff=l_coeff * t / sigma,
            sigma=t,
            Q_chol=L * math.sqrt(t / sigma),
            **base,
        )
        np.testing.assert_allclose(
            float(m2["observer"]), float(m1["observer"]), rtol=1e-10
        )
        np.testing.assert_allclose(
            np.asarray(m2["P"]), np.asarray(m1["P"]), rtol=1e-9, atol=1e-13
        )
    # not neutral: at fixed (l_coeff, delta, Q) sigma changes the margin
    m3 = _m(l_coeff=l_coeff, sigma=2 * sigma, Q_chol=L, **base)
    assert abs(float(m3["observer"]) - float(m1["observer"])) > 1e-3
    # best-Q margin: identical for (l, sigma) and (l t/sigma, t)
    A1 = observer_matrix(
        jnp.asarray(l_coeff),
        jnp.asarray(1.5),
        jnp.asarray(sigma),
        jnp.asarray([1.0, 0.4]),
    )
    A2 = observer_matrix(
        jnp.asarray(l_coeff * 3 / sigma),
        jnp.asarray(1.5),
        jnp.asarray(3.0),
        jnp.asarray([1.0, 0.4]),
    )
    b1 = search_observer_q(A1, sigma, IOTA, 1.0, 300)["unscaled"]["margin"]
    b2 = search_observer_q(A2, 3.0, IOTA, 1.0, 300)["unscaled"]["margin"]
    np.testing.assert_allclose(b1, b2, rtol=1e-8)


# --- best Q


def test_best_q_matches_grid_order2():
    A = np.array([[-3.0, 1.0], [-5.0, 0.0]])
    wbar = 0.2
    res = search_observer_q(jnp.asarray(A), 1.0, IOTA, wbar, 500)["unscaled"]
    best_grid = -np.inf
    for c in np.logspace(-3, 3, 121):
        for b in np.linspace(-0.995, 0.995, 81) * math.sqrt(c):
            Q = np.array([[1.0, b], [b, c]])
            P = sl.solve_continuous_lyapunov(A.T, -Q)
            r = np.linalg.eigvalsh(Q)[0] ** 2 / np.linalg.norm(P, 2) ** 2
            best_grid = max(best_grid, math.log(r))
    assert res["log_ratio"] >= best_grid - 1e-3
    K = wbar**2 * 3 + wbar**4
    np.testing.assert_allclose(
        res["margin"], math.exp(res["log_ratio"]) / (4 * 2.6) - K, rtol=1e-9
    )
    # the returned Q gives the returned margin (independent evaluation)
    Q = res["Q"]
    P = sl.solve_continuous_lyapunov(A.T, -Q)
    ref = np.linalg.eigvalsh(Q)[0] - 2.6 * np.linalg.norm(P, 2) ** 2 - K
    np.testing.assert_allclose(res["margin"], ref, rtol=1e-9, atol=1e-12)


# --- the paper


@pytest.fixture(scope="module")
def paper_cert():
    return certify(paper_proposed(), ehs_preset("paper"))


def test_paper_gains(paper_cert):
    cert = paper_cert
    assert cert.hurwitz
    obs = [c for c in cert.conditions if c["name"] == "observer"]
    assert len(obs) == 1 and obs[0]["holds"] is False
    mi, mb = cert.observer_margin_identity_Q, cert.observer_margin_best_Q
    assert np.isfinite(mi) and np.isfinite(mb) and mi < 0 and mb < 0
    assert mb >= mi
    assert mb <= cert.observer_margin_upper_bound + 1e-6 * abs(mb)
    K = 150.0**2 * (2 + (1 / 0.327) ** 2) + 150.0**4
    np.testing.assert_allclose(mb, -K, rtol=1e-6)
    assert not cert.all_hold
    by = {(c["name"], c["k"]): c for c in cert.conditions}
    np.testing.assert_allclose(
        [by[("omega", k)]["margin"] for k in (1, 2, 3)], [-7.6, 22.4, 292.4]
    )
    np.testing.assert_allclose(
        [by[("kappa", k)]["margin"] for k in (1, 2, 3)], [998, 598, 2998]
    )
    np.testing.assert_allclose(
        [by[("kappa_iota", k)]["margin"] for k in (1, 2, 3)], [998.4, 598.4, 2998.4]
    )
    np.testing.assert_allclose(
        [by[("lambda", k)]["margin"] for k in (1, 2, 3)], [0, 2e-4, 2e-4], atol=1e-15
    )
    # step 1 has no unknown part: reported, failing, not applicable
    assert (
        by[("omega", 1)]["holds"] is False and by[("omega", 1)]["applicable"] is False
    )
    assert by[("lambda", 1)]["applicable"] is False
    assert all(c["applicable"] for c in cert.conditions if c["k"] in (2, 3))
    assert cert.sigma_cancels["value"] is True
    assert cert.Tc_bound is None and cert.W_bound is None and cert.Gamma1 < 0
    r = cert.rescaled
    assert r["done"] and r["observer_margin"] >= mb and not r["holds"]
    assert r["observer_margin"] <= r["upper_bound_any_scaling"] + 1e-6 * abs(
        r["upper_bound_any_scaling"]
    )
    assert any("ASSUMED" in a for a in cert.assumptions)
    d = cert.to_dict()
    s = json.dumps(d, allow_nan=False)
    for key in (
        "hurwitz",
        "eigenvalues",
        "conditions",
        "observer_margin_identity_Q",
        "observer_margin_best_Q",
        "best_Q",
        "sigma_cancels",
        "Gamma1",
        "Gamma2",
        "C",
        "Tc_bound",
        "W_bound",
        "rescaled",
        "assumptions",
        "all_hold",
    ):
        assert key in d, key
    assert len(d["eigenvalues"]) == 3 and len(d["eigenvalues"][0]) == 2
    assert "observer" in s
    table = format_table(cert)
    for word in (
        "omega",
        "lambda",
        "observer",
        "kappa_iota",
        "Gamma1",
        "Gamma2",
        "T_c",
        "assumptions",
    ):
        assert word in table


def test_rescaling_is_a_similarity():
    c, p = paper_proposed(), ehs_preset("paper")
    cert = certify(c, p, optimise_Q=False)
    r = cert.rescaled
    s = np.asarray(r["scaling"])
    A = np.asarray(observer_matrix(c.l_coeff, c.delta, c.sigma, p.g_bounds()))
    g = np.asarray(p.g_bounds())
    g_s = g * s[:-1] / s[1:]
    np.testing.assert_allclose(r["g_scaled"], g_s, rtol=1e-10)
    At = np.asarray(
        observer_matrix(
            jnp.asarray(r["l_coeff_scaled"]), c.delta, c.sigma, jnp.asarray(g_s)
        )
    )
    np.testing.assert_allclose(At, np.diag(s) @ A @ np.diag(1 / s), rtol=1e-10)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(At)),
        np.sort_complex(np.linalg.eigvals(A)),
        rtol=1e-6,
    )
    # the unscaled verdict is not replaced
    assert cert.observer_margin_best_Q == cert.observer_margin_identity_Q


# --- (69)-(71)


def _all_known_controller(kappa=(5.0, 5.0), eta=(1.0, 1.0)):
    return Proposed(
        kappa=kappa,
        eta=eta,
        gamma=0.0,
        lam=0.0,
        theta0=0.0,
        omega=0.0,
        l_coeff=(2.0, 1.0),
        delta=1.0,
        sigma=1.0,
        bases=(None, None),
        iota=(3, 5),
    )


def test_rates_time_and_bound_when_conditions_hold():
    cert = certify(
        _all_known_controller(), ChainPlant(g=(1.0, 1.0)), lambda0=0.5, W0=2.0
    )
    assert cert.hurwitz and cert.all_hold
    assert all(
        not c["applicable"] for c in cert.conditions if c["name"] in ("omega", "lambda")
    )
    obs = cert.observer_margin_best_Q
    assert 0 < obs <= 1 / 2.6  # structural bound g^2/(2+iota) with K = 0
    np.testing.assert_allclose(cert.Gamma1, min(obs, 8.0, 8.4))
    np.testing.assert_allclose(cert.Gamma2, 2**0.8)
    np.testing.assert_allclose(
        cert.C, 1.0 * 1.0 + 5 * 0.4 / 2
    )  # g_1 varpi_2 + (2n+1)(1-iota)/2
    g1, g2, C, b = cert.Gamma1, cert.Gamma2, cert.C, 0.2
    t1 = math.log((0.5 * g1 * 2.0**b + g2) / g2) / (0.5 * g1 * b)
    t2 = math.log((g1 * 2.0**b + 0.5 * g2) / (0.5 * g2)) / (g1 * b)
    np.testing.assert_allclose(cert.Tc_bound, max(t1, t2))
    np.testing.assert_allclose(
        cert.W_bound, min(C / (0.5 * g1), (C / (0.5 * g2)) ** (1 / 0.8))
    )
    assert any("varpi" in a for a in cert.assumptions)
    assert not any("W_n(t0)" in a for a in cert.assumptions)
    json.dumps(cert.to_dict(), allow_nan=False)
    # user bounds replace the assumed ones
    cert2 = certify(
        _all_known_controller(),
        ChainPlant(g=(1.0, 1.0)),
        bounds={"varpi": [0.0]},
        optimise_Q=True,
        rescale=False,
    )
    np.testing.assert_allclose(cert2.C, 5 * 0.4 / 2)
    assert not any("varpi" in a for a in cert2.assumptions)


def test_gamma1_nonpositive_gives_no_bound():
    cert = certify(
        _all_known_controller(kappa=(0.9, 5.0)), ChainPlant(g=(1.0, 1.0)), rescale=False
    )
    assert cert.Gamma1 <= 0 and not cert.all_hold
    assert cert.Tc_bound is None and cert.W_bound is None
    assert "Lemma 3 does not apply" in cert.notes["Tc_bound"]
    assert settling_time_bound(-1.0, 1.0, IOTA, 0.5, 1.0)[0] is None
    assert ultimate_bound(1.0, 0.0, 1.0, IOTA, 0.5)[0] is None
    assert ultimate_bound(1.0, 1.0, math.inf, IOTA, 0.5)[0] is None


def test_margins_of_jit_vmap():
    from ehsjax._certificate import margins_of

    c, p = paper_proposed(), ehs_preset("paper")
    direct = margins_of(c, p)
    np.testing.assert_allclose(direct["omega"], [-7.6, 22.4, 292.4])
    assert bool(direct["hurwitz"]) and float(direct["observer"]) < 0

    def f(delta):
        return margins_of(paper_proposed(delta=delta), p)

    deltas = jnp.asarray([500.0, 2000.0])
    out = jax.jit(jax.vmap(f))(deltas)
    assert out["observer"].shape == (2,) and out["kappa"].shape == (2, 3)
    np.testing.assert_allclose(out["observer"][1], direct["observer"], rtol=1e-10)
    assert all(np.isrealobj(np.asarray(v)) for v in out.values())
