"""Robust tuning (ehsjax/_batch/_robust_tune.py): bad input, and a short run certified on
fresh plants."""

import json

import pytest
from helpers import SCENARIO_SPEC as SPEC
from helpers import SCENARIO_T1 as T1
from helpers import strict_loads

import ehsjax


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
    strict_loads(json.dumps(r.to_dict(), allow_nan=False))
