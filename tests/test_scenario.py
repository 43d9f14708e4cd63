"""Scenario certificates, the spec's margins, gradient falsification and robust tuning.

The binomial statements are checked against hand-computed values; the runs use
the PID on the EHS over short horizons (a few thousand steps each), so that the
file stays well under a minute on a 2-core CPU.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import refused

import ehsjax
from ehsjax._app._cli import main
from ehsjax._batch import _scenario
from ehsjax._batch._binomial import binomial_cdf, statement, violation_lower_bound
from ehsjax._batch._spec import FAILED_MARGIN
from ehsjax._core._json import strict_json

T1 = 0.2  # steady window [0.1, 0.2] s
SPEC = ehsjax.Spec(e_max=4e-3, u_max=150.0)


@pytest.fixture(scope="module")
def loop():
    plant = ehsjax.make_plant("ehs", "paper")
    return plant, ehsjax.make_controller("pid", plant)


def _strict_loads(text):
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")

    return json.loads(text, parse_constant=bad)


# ---- the binomial statements -----------------------------------------------------------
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


# ---- the spec ------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_spec_bad_bounds_raise_naming_the_value(bad):
    with pytest.raises(ValueError, match="e_max"):
        ehsjax.Spec(e_max=bad, u_max=1.0)
    with pytest.raises(ValueError, match="rms_max"):
        ehsjax.Spec(e_max=1.0, u_max=1.0, rms_max=bad)


def test_spec_margins_on_dicts_and_arrays():
    spec = ehsjax.Spec(e_max=2.0, u_max=10.0, rms_max=1.0)
    sim_like = {"max_abs_error_steady": 1.0, "max_abs_u": 5.0, "rms_error_steady": 0.5, "success": True}
    m = spec.margins(sim_like, 0)
    assert {k: float(v) for k, v in m.items()} == {"stable": 1.0, "max_abs_error_steady": 0.5, "max_abs_u": 0.5,
                                                  "rms_error_steady": 0.5}
    arrays = {"max_abs_error_steady": np.array([1.0, 4.0, np.inf]), "max_abs_u": np.array([5.0, 5.0, np.inf]),
              "rms_error_steady": np.array([0.1, 0.1, np.inf])}
    m = spec.margins(arrays, np.array([0, 0, 1]))
    np.testing.assert_allclose(m["max_abs_error_steady"], [0.5, -1.0, FAILED_MARGIN])
    np.testing.assert_allclose(m["stable"], [1.0, 1.0, FAILED_MARGIN])
    assert all(np.all(np.isfinite(v)) for v in m.values())
    np.testing.assert_array_equal(np.asarray(spec.holds(arrays, np.array([0, 0, 1]))), [True, False, False])


def test_spec_margins_vmap_and_grad():
    spec = ehsjax.Spec(e_max=2.0, u_max=10.0)

    def f(e, code):
        return spec.margins({"max_abs_error_steady": e, "max_abs_u": 1.0}, code)["max_abs_error_steady"]

    assert float(jax.grad(f)(1.0, 0)) == pytest.approx(-0.5)
    assert float(jax.grad(f)(jnp.inf, 0)) == 0.0  # failed: finite value, zero gradient
    assert float(jax.grad(f)(1.0, 1)) == 0.0
    out = jax.vmap(f)(jnp.array([0.0, 1.0, 2.0]), jnp.array([0, 0, 0]))
    np.testing.assert_allclose(out, [1.0, 0.5, 0.0])


# ---- the certificate -----------------------------------------------------------------
def test_certificate_is_reproducible_and_strict_json(loop):
    plant, c = loop
    kw = dict(n_samples=4, epsilon=0.2, beta=0.2, t1=T1)
    a = ehsjax.scenario_certificate(plant, c, SPEC, seed=3, **kw)
    b = ehsjax.scenario_certificate(plant, c, SPEC, seed=3, **kw)
    other = ehsjax.scenario_certificate(plant, c, SPEC, seed=4, **kw)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
        assert not np.array_equal(a.params[k], other.params[k])
        lo, hi = a.box[k]
        assert np.all((a.params[k] >= lo) & (a.params[k] <= hi))
    np.testing.assert_array_equal(a.smallest, b.smallest)
    assert a.n_samples == 4 and a.n_violations == int(np.sum(a.smallest < 0))
    assert a.worst["smallest_margin"] == pytest.approx(float(a.smallest.min()))
    assert a.nominal["params"]["m"] == pytest.approx(0.327)
    doc = _strict_loads(json.dumps(a.to_dict(), allow_nan=False))
    assert len(doc["samples"]) == 4 and doc["seed"] == 3
    assert doc["how"]["solver"]["method"] == ehsjax.DEFAULT_SOLVER.method


def test_tiny_e_max_gives_k_equal_to_n(loop):
    plant, c = loop
    cert = ehsjax.scenario_certificate(plant, c, ehsjax.Spec(e_max=1e-9, u_max=1e6), n_samples=4, epsilon=0.2,
                                       beta=0.2, t1=T1)
    assert cert.n_violations == cert.n_samples == 4
    assert cert.epsilon_bound == 1.0 and not cert.holds
    assert np.all(cert.margins["max_abs_error_steady"] < 0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(epsilon=0.0, beta=0.1), "epsilon"),
        (dict(epsilon=0.1, beta=1.0), "beta"),
        (dict(epsilon=0.1, beta=0.1, box={"m": (0.4, 0.3)}), "inverted"),
        (dict(epsilon=0.1, beta=0.1, params=("m", "zz")), "zz"),
        (dict(epsilon=0.1, beta=0.1, params=("m", "Kp")), "Kp"),
        (dict(epsilon=0.1, beta=0.1, params=("m",), box={"b1": (1.0, 2.0)}), "b1"),
        (dict(epsilon=0.1, beta=0.1, box={"m": (-1.0, 0.3)}), "parameter m"),
        (dict(epsilon=0.1, beta=0.1, spread=1.5), "spread"),
        (dict(epsilon=0.1, beta=0.1, n_samples=0), "n_samples"),
        (dict(epsilon=0.1, beta=0.1, seed=-1), "seed"),
    ],
)
def test_bad_inputs_raise_before_running(loop, monkeypatch, kwargs, word):
    plant, c = loop

    def no_run(*a, **k):
        raise AssertionError("ran before validating")

    monkeypatch.setattr(_scenario, "sweep", no_run)
    with pytest.raises(ValueError, match=word):
        ehsjax.scenario_certificate(plant, c, SPEC, t1=T1, **kwargs)


# ---- falsification -------------------------------------------------------------------
def test_falsifier_finds_a_margin_no_better_than_random(loop):
    plant, c = loop
    cert = ehsjax.scenario_certificate(plant, c, SPEC, n_samples=4, epsilon=0.2, beta=0.2, seed=0, t1=T1)
    # Two Adam steps of half the box's width each reach the worst corner of this box
    # (m, b1, Ct, Fext at their highs, beta and kt at their lows: measured).
    f = ehsjax.falsify(plant, c, SPEC, init=cert, starts=2, steps=2, learning_rate=0.5, t1=T1, seed=0)
    cmp = f.comparison
    assert cmp["random_rollouts"] == cmp["gradient_rollouts"] == 6
    assert cmp["gradient_worst_margin"] <= cmp["random_worst_margin"]
    assert cmp["gradient_worst_margin"] <= cmp["start_worst_margin"] + 1e-12
    assert cmp["start_worst_margin"] == pytest.approx(float(cert.smallest.min()), rel=1e-9)
    # The worst case re-evaluated with `simulate` has the margin tracked during the search.
    it, st = f.worst["found_at"]["iteration"], f.worst["found_at"]["start"]
    assert f.worst["target_margin"] == f.worst["smallest_margin"]
    assert f.worst["smallest_margin"] == pytest.approx(float(f.history["exact"][it, st]), rel=1e-6, abs=1e-9)
    for k, (lo, hi) in f.box.items():
        assert lo <= f.worst["params"][k] <= hi
    _strict_loads(json.dumps(f.to_dict(), allow_nan=False))
    import matplotlib.pyplot as plt

    from ehsjax.plot import fig_falsification, fig_scenario

    for fig in (fig_scenario(cert), fig_falsification(f)):
        assert len(fig.axes) >= 2
        plt.close(fig)


def test_surrogate_bounds_the_maximum():
    from ehsjax._batch._falsify import _pnorm_max

    r = jnp.array([0.0, 0.5, 2.0, 1.0])
    w = jnp.array([0.0, 1.0, 1.0, 1.0])
    s = float(_pnorm_max(r, w, 16.0))
    assert 3 ** (-1 / 16) * 2.0 <= s <= 2.0
    assert np.isfinite(jax.grad(lambda x: _pnorm_max(x, w, 16.0))(r)).all()


# ---- robust tuning -------------------------------------------------------------------
def test_tune_robust_bad_inputs_raise(loop):
    plant, c = loop
    with pytest.raises(ValueError, match="certify_seed"):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp",), seed=1, certify_seed=1, t1=T1)
    with pytest.raises(ValueError, match="aggregate"):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp",), aggregate="median", t1=T1)
    with pytest.raises(ValueError, match="plant parameter"):
        ehsjax.tune_robust(plant, c, SPEC, ("m",), t1=T1)


@pytest.mark.slow
def test_tune_robust_runs_and_certifies_on_fresh_plants(loop):
    plant, c = loop
    r = ehsjax.tune_robust(plant, c, SPEC, ("Kp", "Ki"), train_samples=2, steps=2, t1=T1, certify_samples=3,
                           aggregate="worst", learning_rate=0.05)
    assert set(r.final) == {"Kp", "Ki"}
    assert r.certificate_tuned.seed == r.certificate_initial.seed != r.meta["seed"]
    assert r.history["cost"].shape == (3,)
    assert r.margins72_initial is None  # the PID has no NDSO design
    _strict_loads(json.dumps(r.to_dict(), allow_nan=False))


# ---- the command line ----------------------------------------------------------------
def test_cli_scenario_writes_strict_json(tmp_path, capsys):
    out = tmp_path / "cert.json"
    argv = ["certify", "--scenario", "--controller", "pid", "--samples", "4", "--t1", str(T1), "--e-max", "4e-3",
            "--u-max", "150", "--epsilon", "0.2", "--beta", "0.2", "--seed", "1", "--json", str(out)]
    assert main(argv) == 0
    doc = _strict_loads(out.read_text())
    for key in ("n_samples", "n_violations", "epsilon", "beta", "statement", "worst", "samples", "how", "box",
                "seed", "preset"):
        assert key in doc, key
    assert doc["n_samples"] == 4 and len(doc["samples"]) == 4
    assert doc["how"]["solver"]["rtol"] == ehsjax.DEFAULT_SOLVER.rtol and doc["how"]["t1"] == T1
    assert set(doc["worst"]) >= {"params", "margins"}
    assert "violat" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--epsilon", "1.5"], "epsilon"),
        (["--beta", "0"], "beta"),
        (["--params", "m,zz"], "zz"),
        (["--e-max", "-1"], "e_max"),
        (["--u-max", "nan"], "u_max"),
        (["--samples", "0"], "n_samples"),
        (["--plot", "x.jpg"], "--plot"),
        (["--lambda0", "0.3"], "--lambda0"),
        (["--falsify-steps", "2"], "--falsify"),
    ],
)
def test_cli_scenario_bad_input_exit_2(tmp_path, capsys, extra, word):
    out = tmp_path / "c.json"
    argv = ["certify", "--scenario", "--controller", "pid", "--t1", str(T1), "--json", str(out)] + extra
    refused(capsys, argv, word)
    assert not out.exists()


def test_cli_scenario_checks_output_folder_first(tmp_path, capsys):
    bad = tmp_path / "missing" / "c.json"
    assert main(["certify", "--scenario", "--controller", "pid", "--json", str(bad)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["certify", "--epsilon", "0.1"]) == 2  # scenario options without --scenario
    assert "--scenario" in capsys.readouterr().err


def test_json_is_strict_for_failed_runs():
    clean, n = strict_json({"a": [1.0, math.inf, np.float64(np.nan)], "b": np.array([np.inf])})
    assert clean == {"a": [1.0, None, None], "b": [None]} and n == 3


# ---- one plant box, one spread check -------------------------------------------------
def test_spread_is_one_check_on_the_open_interval(loop):
    # Monte Carlo refused 0 and the scenario box accepted it; both now refuse it (a box of
    # zero width holds only the nominal plant) and 1 (a parameter would reach 0).
    from ehsjax._batch._box import parameter_box
    from ehsjax._batch._montecarlo import check_montecarlo

    plant, c = loop
    for bad in (0.0, 1.0, -0.1, 1.5, float("nan"), True, "0.2"):
        for call in (lambda: parameter_box(plant, bad), lambda: check_montecarlo(4, bad),
                     lambda: ehsjax.scenario_certificate(plant, c, SPEC, epsilon=0.1, beta=0.1, spread=bad),
                     lambda: ehsjax.evaluate_generalisation(plant, c, c, T1, spread=bad)):
            with pytest.raises(ValueError, match=r"spread must be a number in \(0, 1\)"):
                call()
    assert parameter_box(plant, 0.5, ("m",)) == {"m": (0.327 * 0.5, 0.327 * 1.5)}


@pytest.mark.parametrize("argv", [["montecarlo", "--samples", "2", "--out", "x.npz"],
                                  ["certify", "--scenario", "--out", "x.json"]])
def test_cli_spread_zero_is_refused_by_both_commands(tmp_path, capsys, argv):
    argv = [a if not a.startswith("x.") else str(tmp_path / a) for a in argv]
    assert main(argv + ["--controller", "pid", "--spread", "0"]) == 2
    assert "spread must be a number in (0, 1)" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_one_box_builder_and_its_default_lists(loop):
    from ehsjax._batch._box import default_parameters, parameter_box
    from ehsjax._batch._generalise import PERTURBED
    from ehsjax._plant import dc_motor_arm_preset

    plant, _ = loop
    # Monte Carlo draws the plant's own list; the scenario certificate and the
    # generalisation check keep their published lists on the EHS models.
    assert tuple(parameter_box(plant, 0.2)) == plant.uncertain_parameters() == tuple(ehsjax.MC_PARAMETERS)
    assert _scenario.default_scenario_parameters(plant) == _scenario.SCENARIO_PARAMETERS
    assert default_parameters(plant, PERTURBED) == PERTURBED
    arm = dc_motor_arm_preset()
    assert not set(_scenario.SCENARIO_PARAMETERS) <= set(arm.parameter_names())
    assert _scenario.default_scenario_parameters(arm) == default_parameters(arm, PERTURBED) == tuple(
        arm.uncertain_parameters())
    box = parameter_box(plant, 0.2, ("m", "b1"), {"b1": (40.0, 60.0)})
    assert box == {"m": pytest.approx((0.327 * 0.8, 0.327 * 1.2)), "b1": (40.0, 60.0)}
    for names, over, word in [(("m", "m"), None, "repeated"), ((), None, "at least one"),
                              (("m",), {"b1": (1.0, 2.0)}, "b1"), (("m",), {"m": (0.4, 0.3)}, "inverted"),
                              (("m",), {"m": (0.3, math.inf)}, "finite"), (("m",), {"m": "ab"}, "pair")]:
        with pytest.raises(ValueError, match=word):
            parameter_box(plant, 0.2, names, over)


def test_falsifier_box_given_needs_no_spread(loop):
    from ehsjax._batch._falsify import _search_box

    plant, _ = loop
    assert _search_box(plant, None, {"m": (0.3, 0.4)}, None, 0.2) == {"m": (0.3, 0.4)}
    assert set(_search_box(plant, None, None, None, 0.2)) == set(_scenario.SCENARIO_PARAMETERS)


def test_result_records_count_their_non_finite_values(tmp_path):
    # A result's to_dict() counts the values it wrote as null; the file writer adds no second note.
    from ehsjax._core._json import json_text, write_json

    clean, n = strict_json({"metrics": {"max_abs_u": np.inf}, "notes": []})
    assert clean == {"metrics": {"max_abs_u": None}, "notes": []} and n == 1
    text = write_json(tmp_path / "r.json", clean)
    assert (tmp_path / "r.json").read_text() == text == json_text(clean)
    assert _strict_loads(text)["notes"] == []
