"""`tune` and its rollout (ehsjax/_batch/_tune.py): gradients through the rollout, finite,
equal to finite differences, plain and under vmap; the constraints, bad input and the
report of a non-finite gradient; the tracking terms; and gradients through the sampled
(digital) loop, `tune(..., sampled=SampledLoop(...))`."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import tuning_cost

import ehsjax as ej
from ehsjax._batch._params import resolve
from ehsjax._batch._tune import TUNE_OPTIONS, rollout_terms, tune
from ehsjax._batch._tuning_setup import lower_bound
from ehsjax._designs import make_controller
from ehsjax._loop._options import Bounds, Options, metric_grid
from ehsjax._plant._base import plant_reference

# Finite differences of an adaptive solve are only as good as its tolerance: compare
# gradients on a tight one, so a mismatch is the gradient's and not the solver's.
GRAD_OPTIONS = ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-11, atol=1e-11), bounds=ej.Bounds(enabled=False))


def _cost(plant, controller, names, t1, ts_dt=5e-4):
    cost = tuning_cost(plant, controller, names, t1, GRAD_OPTIONS, ts_dt)
    return lambda v: cost(v)[0]


def _fd(f, v, i, rel=1e-4):
    h = rel * abs(float(v[i]))
    e = jnp.zeros_like(v).at[i].set(h)
    return (f(v + e) - f(v - e)) / (2 * h)


def test_pid_gradient_matches_finite_differences():
    plant = ej.ehs_preset("paper")
    f = jax.jit(_cost(plant, ej.PID(), ["Kp", "Ki", "Kd"], 0.5))
    v = jnp.array([500.0, 1e4, 0.01])
    g = jax.jit(jax.grad(f))(v)
    assert np.all(np.isfinite(g))
    for i in range(3):
        np.testing.assert_allclose(g[i], _fd(f, v, i), rtol=1e-3)


def test_pid_gradient_does_not_depend_on_the_checkpoint_schedule():
    """Reverse mode recomputes the steps it did not store, and the adaptive controller turns
    a state's last bit into an accept or reject decision: the gradient is the forward run's
    only if every recomputed step is bit-equal to it. With 20 checkpoints nearly every step
    is recomputed. (A batch-of-one form of the field broke this and gave d/dKd 11 % off
    here: `benchmarks/recompute.py`, `docs/recompute.json`.)"""
    import diffrax

    plant, v = ej.ehs_preset("paper"), jnp.array([500.0, 1e4, 0.01])

    def grad(adjoint):
        cost = tuning_cost(plant, ej.PID(), ["Kp", "Ki", "Kd"], 0.5, GRAD_OPTIONS, adjoint=adjoint)
        return jax.jit(jax.grad(lambda v: cost(v)[0]))(v)

    g_default = grad(None)
    g_few = grad(diffrax.RecursiveCheckpointAdjoint(checkpoints=20))
    assert np.all(np.isfinite(g_default))
    np.testing.assert_allclose(g_few, g_default, rtol=1e-9)


@pytest.fixture(scope="module")
def proposed_cost():
    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    names = ["kappa1", "kappa2", "omega2", "omega3"]
    return jax.jit(_cost(plant, c, names, 0.3)), jnp.array([500.0, 300.0, 15.0, 150.0])


def test_proposed_gradient_finite_and_matches_fd(proposed_cost):
    """Through the NDSO, the networks, the filters, sign(z)|z|^iota, the orifice
    square roots, tanh(1e4 v) and the valve's switch on sign(u)."""
    f, v = proposed_cost
    g = jax.jit(jax.grad(f))(v)
    assert np.all(np.isfinite(g))
    for i in range(v.shape[0]):
        # Compared as relative sensitivities d log(cost) / d log(gain); below 1e-7 the
        # finite difference is at the level of the adaptive solver's tolerance.
        np.testing.assert_allclose(g[i] * v[i], _fd(f, v, i, rel=1e-3) * v[i], rtol=1e-3, atol=1e-7)


def test_gradient_under_vmap_equals_single(proposed_cost):
    f, v = proposed_cost
    vs = jnp.stack([v, v * jnp.array([1.1, 0.9, 1.2, 0.8])])
    gb = jax.jit(jax.vmap(jax.grad(f)))(vs)
    g0 = jax.jit(jax.grad(f))(vs[1])
    assert np.all(np.isfinite(gb))
    np.testing.assert_allclose(gb[1], g0, rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(g0))))


def test_gradient_through_the_literal_transient_is_finite():
    """The first 20 ms of the paper's design (|u| ~ 1e4 V, pressures at the rails)."""
    plant = ej.ehs_preset("paper")
    f = jax.jit(_cost(plant, ej.paper_proposed(), ["kappa1", "omega3"], 0.004, ts_dt=1e-4))
    g = jax.jit(jax.grad(f))(jnp.array([500.0, 150.0]))
    assert np.all(np.isfinite(g))


def test_constraints_and_bad_input():
    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    assert c.iota == pytest.approx(0.6)
    assert lower_bound("kappa2", c)[0] == 1.0
    assert lower_bound("omega3", c)[0] == pytest.approx(3.8)
    assert lower_bound("Kp", ej.PID()) == (0.0, "Kp > 0")
    with pytest.raises(ValueError, match="omega2"):
        tune(plant, c.with_gains({"omega2": 3.0}), ["omega2"], steps=1, t1=0.1, log=lambda *a: None)
    with pytest.raises(ValueError, match="nope1"):
        tune(plant, c, ["nope1"], steps=1, t1=0.1)
    with pytest.raises(ValueError, match="steps"):
        tune(plant, c, ["kappa1"], steps=0, t1=0.1)
    with pytest.raises(ValueError, match="t1"):
        tune(plant, c, ["kappa1"], steps=1, t1=-1.0)


def test_tune_lowers_the_cost_and_keeps_constraints():
    plant = ej.ehs_preset("paper")
    res = tune(plant, ej.PID(), ["Kp", "Ki"], t1=0.4, steps=3, starts=2, learning_rate=0.1, log=lambda *a: None)
    assert res.meta["best_cost"] < res.meta["initial_cost"]
    assert np.all(res.history["params"] > 0)
    assert res.history["cost"].shape == (4, 2)


# A point found by sampling gains log-uniformly in x0.1..x10 around the defaults: the
# rollout is finite (cost -4.8498) and its step grows to 4-8.5e-4 s while the command
# filter of step 2 is saturated (chi_1 = vlimit_2 exactly, at rest). Without the step
# cap of `Solver.stability_fraction` that step is beyond Dopri8's stability limit for
# the filter's -1/tau = -1e4 1/s mode: the solution is unaffected (the mode is exactly
# at rest) but the adjoint of the mode grows by |R(h lambda)| > 1 per step; where it
# overflows (with some CPUs' kernels), 0 * inf makes all seven gradients NaN.
SATURATED_POINT = (523.06, 1483.96, 2854.47, 45.670, 22.860, 2417.23, 20728.81)


def _tuning_cost(options, t1=0.5):
    from ehsjax._batch._tune import DEFAULT_PARAMS, TUNE_OPTIONS

    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    spec = tuple(resolve(plant, c, list(DEFAULT_PARAMS)))
    ts = jnp.asarray(metric_grid(t1, 5e-4))
    options = TUNE_OPTIONS if options is None else options
    steady = options.windows(t1)[0]
    ref = ej.paper_reference()

    def f(log_v):
        tr, ef, ch, rms, ceiling, ok = rollout_terms(plant, c, spec, jnp.exp(log_v), ref, t1, ts, options, steady)
        return jnp.log(tr), ok

    return f


def test_gradient_finite_where_a_saturated_filter_sits_at_rest():
    f = _tuning_cost(None)
    lv = jnp.log(jnp.asarray(SATURATED_POINT))
    (val, ok), g = jax.jit(jax.value_and_grad(f, has_aux=True))(lv)
    assert bool(ok) and np.isfinite(float(val))
    assert float(val) == pytest.approx(-4.8498, abs=1e-4)
    assert np.all(np.isfinite(np.asarray(g))), g


def _step_sizes(stability_fraction):
    """The accepted steps of the loop at `SATURATED_POINT` over 0.5 s, with tune's solver."""
    import diffrax

    from ehsjax._batch._params import configure
    from ehsjax._batch._tune import DEFAULT_PARAMS, TUNE_OPTIONS
    from ehsjax._loop._continuous import solve_loop

    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    p, c = configure(plant, c, tuple(resolve(plant, c, list(DEFAULT_PARAMS))), jnp.asarray(SATURATED_POINT))
    s = TUNE_OPTIONS.solver
    options = ej.Options(solver=ej.Solver(s.method, dt=s.dt, rtol=s.rtol, atol=s.atol,
                                          stability_fraction=stability_fraction),
                         bounds=TUNE_OPTIONS.bounds, metric_dt=TUNE_OPTIONS.metric_dt)

    def subs(error_and_u, state):
        return [diffrax.SubSaveAt(steps=True, fn=lambda t, z, args: t)]

    sol = jax.jit(lambda: solve_loop(p, c, ej.paper_reference(), 0.5, subs, options)[0])()
    t = np.asarray(sol.ts[0])
    return np.diff(np.concatenate([[0.0], t[np.isfinite(t)]]))


@pytest.mark.slow
def test_saturated_point_gradient_matches_fd_and_steps_beyond_stability_without_the_cap():
    f = _tuning_cost(None)
    lv = jnp.log(jnp.asarray(SATURATED_POINT))
    g = np.asarray(jax.jit(jax.grad(lambda x: f(x)[0]))(lv))
    # A step of 1e-3 in log(gain): the adaptive solves' own noise in the cost (their step
    # sequences move with the gain) enters the differences as noise / h; with h = 1e-4 it
    # reached 2.2e-6 on kappa3, whose sensitivity is 1e-8. The truncation error of the central
    # difference stays far below 1e-3 of the large sensitivities at this step.
    h = 1e-3
    fv = jax.jit(jax.vmap(lambda x: f(x)[0]))
    E = jnp.eye(7) * h
    fd = np.asarray((fv(lv + E) - fv(lv - E)) / (2 * h))
    # d log(cost) / d log(gain): the large ones (1e-2..0.27) to 1e-3, all to the FD noise.
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=2e-6)
    assert np.max(np.abs(g)) > 0.1
    # The mechanism: without the cap the error control takes steps beyond Dopri8's
    # real-axis stability limit for the command filters' -1/tau = -1e4 1/s mode (the
    # mode at rest, so the solution is unaffected), where its adjoint grows by
    # |R(h lambda)| > 1 per step. Whether that growth, seeded by rounding, overflows
    # depends on the CPU's kernels (it made every gradient NaN with XLA's MLIR emitters
    # on an earlier machine); the cap keeps every step inside the limit by construction.
    from ehsjax._loop._options import REAL_STABILITY_BOUNDARY

    limit = REAL_STABILITY_BOUNDARY["dopri8"] / 1e4
    capped, uncapped = _step_sizes(0.9), _step_sizes(None)
    assert np.max(capped) <= 0.9 * limit * (1 + 1e-9)
    assert np.mean(uncapped > limit) > 0.1, np.mean(uncapped > limit)


@pytest.mark.slow
def test_random_gains_give_finite_gradients_on_finite_rollouts():
    """Gains log-uniform in x0.1..x10 around the defaults (seeded), batched as `tune` does."""
    from ehsjax._batch._tune import DEFAULT_PARAMS

    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    x0 = np.array([c.gains()[n] for n in DEFAULT_PARAMS])
    lows = np.array([lower_bound(n, c)[0] for n in DEFAULT_PARAMS])
    rng = np.random.default_rng(20)
    pts = x0 * np.exp(rng.uniform(np.log(0.1), np.log(10.0), size=(8, 7)))
    pts = np.maximum(pts, lows * 1.05 + 1e-3)
    f = _tuning_cost(None)
    (vals, oks), gs = jax.jit(jax.vmap(jax.value_and_grad(f, has_aux=True)))(jnp.log(jnp.asarray(pts)))
    vals, oks, gs = map(np.asarray, (vals, oks, gs))
    finite = oks & np.isfinite(vals)
    assert finite.sum() >= 3  # the check is about something
    assert np.all(np.isfinite(gs[finite])), (pts[finite], gs[finite])


def test_tune_reports_a_nonfinite_gradient_of_a_finite_rollout(monkeypatch):
    """Never a silent skip: an event in the history, in `meta["events"]` and in the log."""
    import ehsjax._batch._tune as T

    @jax.custom_jvp
    def nan_slope(x):
        return x

    @nan_slope.defjvp
    def _(primals, tangents):
        return primals[0], tangents[0] * jnp.nan

    orig = T.rollout_terms

    def poisoned(plant, controller, spec, values, *a, **k):
        tr, ef, ch, rms, ceiling, ok = orig(plant, controller, spec, values, *a, **k)
        return tr + 0.0 * nan_slope(values[0]), ef, ch, rms, ceiling, ok

    monkeypatch.setattr(T, "rollout_terms", poisoned)
    eqx.clear_caches()  # tune's compiled programs are kept from call to call; trace the poisoned cost
    lines = []
    res = T.tune(ej.ehs_preset("paper"), ej.PID(), ["Kp"], t1=0.1, steps=1, log=lines.append)
    assert res.history["nonfinite_gradient"].shape == (2, 1)
    assert res.history["nonfinite_gradient"].all() and res.history["rejected"].all()
    assert res.meta["nonfinite_gradients"] == 2 and res.meta["events"][0]["kind"] == "nonfinite_gradient"
    assert any("non-finite gradient" in s and "Kp = " in s for s in lines)


def test_tuning_costs_select_their_tracking_term():
    import jax.numpy as jnp

    from ehsjax._batch._tune import TRACKING_TERMS, _raw_terms

    ts = jnp.linspace(0.0, 2.0, 201)
    e = 0.01 * jnp.cos(3.0 * ts) * jnp.exp(-ts)
    em = jnp.stack([e, jnp.sin(ts)], axis=1)
    w = np.asarray(ts) >= 1.0
    en, tn = np.asarray(e), np.asarray(ts)
    want = {"ise": np.mean(en[w] ** 2), "iae": np.mean(np.abs(en[w])), "itae": np.mean(tn[w] * np.abs(en[w]))}
    for term in TRACKING_TERMS:
        assert float(_raw_terms(ts, em, (1.0, 2.0), term)[0]) == pytest.approx(want[term], rel=1e-12)
    assert float(_raw_terms(ts, em, (1.0, 2.0), True)[0]) == pytest.approx(want["itae"], rel=1e-12)
    assert ej.CostWeights(tracking_term="iae").term() == "iae" and ej.CostWeights(itae=True).term() == "itae"
    with pytest.raises(ValueError, match="tracking_term must be one of"):
        ej.tune(ej.ehs_preset("paper"), ej.PID(), ["Kp"], t1=0.1, steps=1, weights=ej.CostWeights(tracking_term="l2"))


# ---- on the sampled (digital) loop ---------------------------------------------------------
def _tracking_fn(plant, controller, names, loop, t1):
    reference = plant_reference(plant, None)
    spec = resolve(plant, controller, names, what="gain")
    loop = loop.checked(plant, controller, reference, t1)
    opts = Options(TUNE_OPTIONS.solver, Bounds(enabled=False), TUNE_OPTIONS.metric_dt, TUNE_OPTIONS.steady_start,
                   TUNE_OPTIONS.transient_end)
    steady, _ = opts.windows(t1)

    def f(x):
        tr, _, _, _, _, ok = rollout_terms(plant, controller, spec, x, reference, t1, None, opts, steady, "ise",
                                           sampled=loop)
        return jnp.where(ok, tr, jnp.nan)

    return f


def _check_against_central_differences(f, x0, rel):
    val, g = jax.jit(jax.value_and_grad(f))(x0)
    g = np.asarray(g)
    assert np.isfinite(float(val)) and np.all(np.isfinite(g)), (val, g)
    ff = jax.jit(f)
    fd = []
    for i in range(len(x0)):
        h = 1e-5 * abs(float(x0[i]))
        fd.append(float(ff(x0.at[i].add(h)) - ff(x0.at[i].add(-h))) / (2 * h))
    fd = np.asarray(fd)
    assert np.all(fd != 0.0)
    np.testing.assert_allclose(g, fd, rtol=rel)
    return float(val), g


def test_sampled_loop_gradient_matches_central_differences():
    # PID at 1 kHz, Euler, 0.05 s (50 samples): reverse mode through the sample scan
    plant = ej.ehs_preset("paper")
    c = ej.PID()
    names = ["Kp", "Kd"]
    f = _tracking_fn(plant, c, names, ej.SampledLoop(Ts=1e-3, method="euler"), 0.05)
    x0 = jnp.array([float(c.gains()[n]) for n in names])
    # 1e-2: the central differences see the adaptive solver's step choice change with the gain
    _check_against_central_differences(f, x0, rel=1e-2)


@pytest.mark.slow
def test_sampled_loop_cost_is_the_digital_one():
    plant = ej.ehs_preset("paper")
    c = ej.PID()
    names = ["Kp", "Ki", "Kd"]
    f = _tracking_fn(plant, c, names, ej.SampledLoop(Ts=1e-3, method="euler"), 0.1)
    x0 = jnp.array([float(c.gains()[n]) for n in names])
    val, _ = _check_against_central_differences(f, x0, rel=1e-2)
    # the sampled cost is not the continuous one (the loop really is the digital one)
    reference = plant_reference(plant, None)
    opts = Options(TUNE_OPTIONS.solver, Bounds(enabled=False), TUNE_OPTIONS.metric_dt, TUNE_OPTIONS.steady_start,
                   TUNE_OPTIONS.transient_end)
    steady, _ = opts.windows(0.1)
    ts = jnp.asarray(ej.metric_grid(0.1, opts.metric_dt))
    cont = float(rollout_terms(plant, c, resolve(plant, c, names, what="gain"), x0, reference, 0.1, ts, opts,
                               steady, "ise")[0])
    assert np.isfinite(cont) and abs(val - cont) > 1e-3 * abs(cont)


def test_sampled_loop_refuses_bad_input_before_computing():
    plant = ej.ehs_preset("paper")
    with pytest.raises(ValueError, match="Ts=0.5"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=ej.SampledLoop(Ts=0.5))
    with pytest.raises(ValueError, match="Ts=-0.001"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=ej.SampledLoop(Ts=-1e-3))
    with pytest.raises(ValueError, match="method='rk4'"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=ej.SampledLoop(Ts=1e-3, method="rk4"))
    with pytest.raises(ValueError, match="delay=2"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=ej.SampledLoop(Ts=1e-3, delay=2))
    with pytest.raises(ValueError, match="bits=40"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=ej.SampledLoop(Ts=1e-3, bits=40))
    with pytest.raises(ValueError, match="sampled must be an ehsjax.SampledLoop"):
        ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, sampled=1e-3)


@pytest.mark.slow
def test_tune_on_the_sampled_loop_lowers_the_sampled_cost():
    plant = ej.ehs_preset("paper")
    loop = ej.SampledLoop(Ts=1e-3, method="euler")
    r = ej.tune(plant, ej.PID(), ["Kp", "Kd"], t1=0.1, steps=3, sampled=loop)
    cost = r.history["cost"][:, 0]
    assert np.all(np.isfinite(cost)) and cost[-1] < cost[0]
    assert r.meta["sampled_loop"]["Ts"] == 1e-3 and r.meta["sampled_loop"]["method"] == "euler"
    assert r.meta["nonfinite_gradients"] == 0
    assert ej.tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1).meta["sampled_loop"] is None


@pytest.mark.slow
@pytest.mark.parametrize("method, delay", [("euler", 0), ("zoh", 1)])
def test_sampled_loop_gradient_of_the_proposed_controller(method, delay):
    # proposed-revised at 10 kHz over 0.05 s (500 samples), its kappa gains
    plant = ej.ehs_preset("paper")
    from ehsjax._designs import make_controller

    c = make_controller("proposed-revised", plant)
    names = ["kappa1", "kappa2", "kappa3"]
    f = _tracking_fn(plant, c, names, ej.SampledLoop(Ts=1e-4, method=method, delay=delay), 0.05)
    x0 = jnp.array([float(c.gains()[n]) for n in names])
    _check_against_central_differences(f, x0, rel=1e-2)


def test_docs_quote_the_gradient_tuning_file():
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = (root / "docs/digital.md").read_text()
    for name in ("tuned_by_gradient.json", "tuned_by_gradient_t2.json"):
        _check_quotes(json.loads((root / "docs/digital" / name).read_text()), text)


def _check_quotes(doc, text):
    assert doc["command"] in text.replace("\\\n    ", "")

    def e(v):
        return f"{v:.2e}".replace("e-0", "e-")

    for r in doc["rows"]:
        for k in ("start_at_tuning_horizon", "tuned_at_tuning_horizon", "start_at_check_horizon",
                  "tuned_at_check_horizon"):
            assert r[k]["result"] == 0 and e(r[k]["max_abs_error_steady"]) in text, (r["rate_hz"], k)
        assert r["designed_gains_at_tuning_horizon"]["result"] == 2
        assert r["rejected_steps"] == 0 and r["nonfinite_gradients"] == 0
