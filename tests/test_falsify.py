"""Gradient falsification (ehsjax/_batch/_falsify.py): no worse than random search, the
smooth surrogate of the maximum, the search box."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import SCENARIO_SPEC as SPEC
from helpers import SCENARIO_T1 as T1
from helpers import strict_loads

import ehsjax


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
    strict_loads(json.dumps(f.to_dict(), allow_nan=False))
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


def test_falsifier_box_given_needs_no_spread(loop):
    from ehsjax._batch._falsify import _search_box

    plant, _ = loop
    assert _search_box(plant, None, {"m": (0.3, 0.4)}, None, 0.2) == {"m": (0.3, 0.4)}
    assert set(_search_box(plant, None, None, None, 0.2)) == set(plant.uncertain_parameters())
