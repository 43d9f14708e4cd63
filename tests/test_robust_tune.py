"""Robust tuning (ehsjax/_batch/_robust_tune.py): bad input, and a short run certified on
fresh plants."""

import json

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import SCENARIO_SPEC as SPEC
from helpers import SCENARIO_T1 as T1
from helpers import strict_loads

import ehsjax
from ehsjax._batch import _robust_tune
from ehsjax._batch._tuning_setup import to_unconstrained


def test_tune_robust_bad_inputs_raise(loop):
    plant, c = loop
    with pytest.raises(ValueError, match="certify_seed"):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp",), seed=1, certify_seed=1, t1=T1)
    with pytest.raises(ValueError, match="aggregate"):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp",), aggregate="median", t1=T1)
    with pytest.raises(ValueError, match="plant parameter"):
        ehsjax.tune_robust(plant, c, SPEC, ("m",), t1=T1)
    with pytest.raises(ValueError, match="adjoint='fast'"):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp",), t1=T1, adjoint="fast")


@pytest.mark.slow
def test_tune_robust_runs_and_certifies_on_fresh_plants(loop):
    plant, c = loop
    r = ehsjax.tune_robust(plant, c, SPEC, ("Kp", "Ki"), train_samples=2, steps=2, t1=T1, certify_samples=3,
                           aggregate="worst", learning_rate=0.05)
    assert set(r.final) == {"Kp", "Ki"}
    assert r.certificate_tuned.seed == r.certificate_initial.seed != r.meta["seed"]
    assert r.history["cost"].shape == (3,)
    assert r.margins72_initial is None  # the PID has no NDSO design
    strict_loads(json.dumps(r.to_dict(), allow_nan=False))


class _Captured(Exception):
    pass


def _training_gradient(monkeypatch, loop, adjoint):
    """The gradient of `tune_robust`'s training cost at the initial gains (PID, Kp and Ki,
    two training plants) under `adjoint`: the step function captured before the descent."""
    seen = {}

    def capture(pb, step, log):
        seen.update(pb=pb, step=step)
        raise _Captured

    monkeypatch.setattr(_robust_tune, "_descend", capture)
    plant, c = loop
    with pytest.raises(_Captured):
        ehsjax.tune_robust(plant, c, SPEC, ("Kp", "Ki"), train_samples=2, t1=0.3, certify_samples=0, adjoint=adjoint)
    pb, step = seen["pb"], seen["step"]
    tl, norms, ceil0 = step.args[:3]
    cost = _robust_tune._aggregated_cost(tl, norms, ceil0)
    w0 = to_unconstrained(pb.gains.initial, pb.gains.lows)
    return np.asarray(jax.jit(jax.grad(lambda w: cost(w)[0]))(jnp.asarray(w0))), pb.s["adjoint"]


def test_robust_gradient_by_the_adjoint_is_reverse_modes(monkeypatch, loop):
    """The default gradient (`ExponentialAdjoint()`, in the gains only) agrees with reverse
    mode through the solver over the training plants (PID over 0.3 s: the adjoint's
    frozen Jacobians are good to ~1e-3 of the largest sensitivity there)."""
    g_adj, default = _training_gradient(monkeypatch, loop, None)
    g_rev, _ = _training_gradient(monkeypatch, loop, diffrax.RecursiveCheckpointAdjoint())
    assert isinstance(default, ehsjax.ExponentialAdjoint)
    assert np.all(np.isfinite(g_adj)) and np.max(np.abs(g_rev)) > 0
    np.testing.assert_allclose(g_adj, g_rev, rtol=0, atol=5e-3 * np.max(np.abs(g_rev)))
