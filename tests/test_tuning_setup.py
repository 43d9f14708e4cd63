"""The tuning set-up `tune`, `tune_robust` and `ehsjax tune` share (ehsjax/_batch/_tuning_setup.py):
constraints, the rejected-step back-off and the stop on non-finite gains."""

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._app._cli import main
from ehsjax._batch import _robust_tune
from ehsjax._batch._tuning_setup import guarded_update, iterate, lower_bound, optimiser, tuned_gains

SPEC = ej.Spec(e_max=4e-3, u_max=150.0)


def _step(cost_fn, opt, *, batched):
    """The jitted `step(w, state)` that `tune` and `tune_robust` build from `guarded_update`."""
    return eqx.filter_jit(lambda w, state: guarded_update(cost_fn, opt, w, state, batched=batched))


def _cliff(w):
    """Finite (and decreasing in w) below w = 0.05, infinite beyond: a step past it fails."""
    j = -jnp.sum(w)
    return jnp.where(jnp.all(w < 0.05), j, jnp.inf), ()


@pytest.mark.parametrize("batched", [False, True])
def test_a_rejected_step_backs_off_halfway_to_the_best_point(batched):
    opt = optimiser(0.3)
    w0 = jnp.zeros((2, 1)) if batched else jnp.zeros(1)
    seen = []
    best_w, best_j, stopped = iterate(_step(_cliff, opt, batched=batched), w0, opt, lows=np.zeros(1),
                                      names=["g"], steps=3, learning_rate=0.3,
                                      record=lambda it, w, j, aux, good, gf: seen.append((np.ravel(w)[0], good)))
    w = [s[0] for s in seen]
    good = [bool(np.all(s[1])) for s in seen]
    assert stopped is None and good == [True, False, False, False]
    assert w[1] == pytest.approx(0.3)  # Adam's first step moves by the learning rate, over the cliff
    assert w[2] == pytest.approx(0.5 * w[1]) and w[3] == pytest.approx(0.25 * w[1])  # halfway back, twice
    assert np.ravel(best_w)[0] == 0.0 and np.all(best_j == 0.0)


def test_an_update_to_non_finite_gains_stops_the_run():
    opt = optimiser(1e6)  # exp(w) overflows after the first step
    lines = []
    best_w, best_j, stopped = iterate(_step(lambda w: (-jnp.sum(w), ()), opt, batched=False), jnp.zeros(1),
                                      opt, lows=np.zeros(1), names=["g"], steps=5, learning_rate=1e6,
                                      record=lambda *a: lines.append("iteration"), log=lines.append)
    assert stopped.startswith("stopped at iteration 1 of 5") and "g = inf" in stopped
    assert lines == ["iteration", stopped]
    assert np.ravel(best_w)[0] == 0.0


def test_constraints_are_read_by_the_controllers_own_addressing():
    plant = ej.ehs_preset("paper")
    c = ej.make_controller("proposed-revised", plant)
    assert lower_bound("lambda1", c) == (0.0, "lambda_k > 0 (72)")
    with pytest.raises(ValueError, match="unknown gain name 'kappa'"):
        lower_bound("kappa", c)
    gains = tuned_gains(plant, c, ["kappa1", "omega2"])
    assert gains.constraints == {"kappa1": "kappa_k > 1 (72)", "omega2": "2 omega_k - 7 - iota > 0 (72)"}
    assert gains.lows[1] == pytest.approx((7 + c.iota) / 2)
    with pytest.raises(ValueError, match=r"initial omega2 = 3 violates its constraint 2 omega_k - 7 - iota > 0"):
        tuned_gains(plant, c.with_gains({"omega2": 3.0}), ["omega2"])


def test_cli_refuses_an_initial_gain_outside_its_constraint(tmp_path, capsys):
    """The CLI refuses with the library's message, named after the flag, before computing."""
    gains = tmp_path / "g.json"
    gains.write_text('{"omega2": 3.0}')
    out = tmp_path / "t.json"
    code = main(["tune", "--controller", "proposed-revised", "--gains", str(gains), "--params", "omega2",
                 "--t1", "0.1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--params: initial omega2 = 3 violates its constraint" in err, err
    assert not out.exists()


@pytest.mark.slow
def test_tune_robust_backs_off_after_a_failed_step(monkeypatch):
    """(About a minute: the gradient over the training plants compiles.) Every rollout away
    from the initial Kp is made to fail: the step after the first is rejected and the
    next point lies halfway back, as in `tune`."""
    kp0 = float(ej.PID().Kp)
    orig = _robust_tune.rollout

    def fails_when_moved(p, c, *a, **k):
        ts, em, code, stats = orig(p, c, *a, **k)
        return ts, em, jnp.where(jnp.abs(c.Kp - kp0) > 1e-9 * kp0, 1, code), stats

    monkeypatch.setattr(_robust_tune, "rollout", fails_when_moved)
    eqx.clear_caches()  # tune_robust's compiled programs are kept from call to call; trace the patched rollout
    plant = ej.make_plant("ehs", "paper")
    r = ej.tune_robust(plant, ej.PID(), SPEC, ("Kp",), train_samples=1, steps=2, t1=0.05, certify_samples=0,
                       adjoint=diffrax.RecursiveCheckpointAdjoint())  # through the patched `rollout`
    logk = np.log(r.history["params"][:, 0])
    assert r.history["rejected"].tolist() == [False, True, True]
    assert logk[1] != logk[0]
    assert logk[2] - logk[0] == pytest.approx(0.5 * (logk[1] - logk[0]), rel=1e-9)
    assert r.final == {"Kp": pytest.approx(kp0, rel=1e-12)} and r.meta["stopped"] is None


@pytest.mark.slow
def test_tune_robust_stops_on_non_finite_gains():
    """(About a minute.) As `tune`: learning rate 1e6 sends Kp to inf after one step; the
    run stops, says so, and keeps the best finite gains."""
    plant = ej.make_plant("ehs", "paper")
    lines = []
    r = ej.tune_robust(plant, ej.PID(), SPEC, ("Kp", "Ki"), train_samples=1, steps=3, t1=0.05, learning_rate=1e6,
                       certify_samples=0, log=lines.append)
    assert r.meta["stopped"] and "non-finite" in r.meta["stopped"] and r.meta["stopped"] in lines
    assert r.history["cost"].shape[0] < 4
    assert all(math.isfinite(v) for v in r.final.values())


def test_tune_robust_checks_its_inputs_as_tune_does():
    """Both tuners refuse bad weights and learning rates (one `check_weights`, as `tune`
    always did) before anything is compiled."""
    plant = ej.make_plant("ehs", "paper")
    shared = [({"weights": ej.CostWeights(effort=-1.0)}, "weights.effort"),
              ({"weights": ej.CostWeights(tracking_term="max")}, "weights.tracking_term"),
              ({"learning_rate": 0.0}, "learning_rate"), ({"learning_rate": math.nan}, "learning_rate"),
              ({"steps": True}, "steps")]
    for bad, word in shared:
        with pytest.raises(ValueError, match=word):
            ej.tune(plant, ej.PID(), ["Kp"], t1=0.2, **bad)
    for bad, word in shared + [({"spec_target": 1.0}, "spec_target"), ({"temperature": -1.0}, "temperature")]:
        with pytest.raises(ValueError, match=word):
            ej.tune_robust(plant, ej.PID(), SPEC, ("Kp",), t1=0.2, certify_samples=0, **bad)
