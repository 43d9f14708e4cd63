"""Randomised checks (hypothesis): valid gains, plants and references never give NaN.

The boxes, documented here and in the strategies below:

- gains: +-30% around the defaults (PID: Kp, Ki, Kd; proposed-revised: the gains
  `ehsjax.tune` adjusts, kappa1-3, omega2-3, gamma2-3, and the observer bandwidth delta);
- plants: +-20% around the paper preset for m, beta, Ct, b1, b2, Fext, V10, V20, kt,
  A1, A2, Ps (the controller keeps its nominal model: a mismatched plant);
- references: one or two sines (a fixed structure, so one compile), offset and
  amplitudes inside the stroke [0, L] with 1 cm to spare, 0.1-1 Hz, any phase.

A run either succeeds with finite metrics or is flagged (result code != 0) with inf
error metrics; never NaN. Horizons are short (t1 <= 0.3 s) and examples few; every
test compiles once (new values of the same structure do not recompile). The gradient
checks (30-50 s, mostly compile) are marked slow; tests/test_tune.py has the fixed-point ones.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import tuning_cost
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ehsjax as ej
from ehsjax._batch._sweep import sweep

SETTINGS = dict(deadline=None, database=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
PLANT_PARAMS = ("m", "beta", "Ct", "b1", "b2", "Fext", "V10", "V20", "kt", "A1", "A2", "Ps")
PROPOSED_GAINS = ("kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3", "delta")
ERRORS = ("max_abs_error_steady", "rms_error_steady", "peak_abs_error_transient")
NOMINAL = ej.ehs_preset("paper")


def _around(values: dict, names, rel):
    """A strategy of `{name: value}` uniform-ish in `+-rel` around `values`."""
    return st.fixed_dictionaries(
        {n: st.floats(1.0 - rel, 1.0 + rel).map(lambda f, v=float(values[n]): f * v) for n in names})


plants = _around(NOMINAL.parameters(), PLANT_PARAMS, 0.2).map(lambda d: NOMINAL.replace(**d))


@st.composite
def references(draw, n_sines=2, stroke=float(NOMINAL.L), spare=0.01):
    amps = [draw(st.floats(0.0, 0.1)) for _ in range(n_sines)]
    room = stroke - 2 * spare - 2 * sum(amps)
    offset = spare + sum(amps) + draw(st.floats(0.0, 1.0)) * room
    freqs = [draw(st.floats(0.1, 1.0)) for _ in range(n_sines)]
    phases = [draw(st.floats(0.0, 2 * math.pi)) for _ in range(n_sines)]
    ref = ej.SineSumReference(offset, amps, freqs, phases)
    lo, hi = ref.bounds()
    assert 0.0 <= lo and hi <= stroke  # the strategy's own promise
    return ref


def _never_nan(sim, record=True):
    if record:
        event(f"result code {sim.result}")  # shown by --hypothesis-show-statistics
    m = sim.metrics
    values = [m[k] for k in (*ERRORS, "max_abs_u")]
    assert not any(math.isnan(v) for v in values), m
    if sim.result == 0:
        assert m["success"] and all(math.isfinite(v) for v in values), m
    else:
        assert not m["success"] and all(math.isinf(m[k]) for k in ERRORS), (sim.result, m)


@settings(max_examples=8, **SETTINGS)
@given(gains=_around(ej.PID().gains(), ("Kp", "Ki", "Kd"), 0.3), plant=plants, ref=references())
def test_pid_random_runs_are_finite_or_flagged(gains, plant, ref):
    sim = ej.simulate(plant, ej.PID().with_gains(gains), ref, 0.2)
    _never_nan(sim)


def test_a_diverging_run_is_flagged_with_inf_not_nan():
    # The random boxes above all give stable runs; this load (2 kN against the paper's
    # 10 N) pushes the piston out of the stroke: the flagged branch of `_never_nan`.
    ref = ej.SineSumReference(0.25, [0.2, 0.0], [0.5, 1.0])  # the two-sine structure compiled above
    sim = ej.simulate(NOMINAL.replace(Fext=2000.0), ej.PID(), ref, 0.2)
    assert sim.result != 0
    _never_nan(sim, record=False)


@settings(max_examples=5, **SETTINGS)
@given(gains=_around(ej.make_controller("proposed-revised").gains(), PROPOSED_GAINS, 0.3), plant=plants,
       ref=references())
def test_proposed_revised_random_runs_are_finite_or_flagged(gains, plant, ref):
    c = ej.make_controller("proposed-revised", NOMINAL).with_gains(gains)
    sim = ej.simulate(plant, c, ref, 0.2)
    _never_nan(sim)
    if sim.result == 0:
        assert np.all(np.isfinite(sim.diagnostics["xhat"]))


# ---- gradients of the tuning cost ---------------------------------------------------------
T1_GRAD = 0.3
_OPTIONS = ej.Options(bounds=ej.Bounds(enabled=False))


def _cost(controller, names, t1=T1_GRAD):
    return tuning_cost(NOMINAL, controller, names, t1, _OPTIONS)


_PID_COST = _cost(ej.PID(), ["Kp", "Ki", "Kd"])
_PID_F = jax.jit(lambda v: _PID_COST(v)[0])
_PID_G = jax.jit(jax.grad(lambda v: _PID_COST(v)[0]))
_PID_OK = jax.jit(lambda v: _PID_COST(v)[1])


@pytest.mark.slow  # about 30 s: the gradient and the forward rollout compile
@settings(max_examples=5, **SETTINGS)
@given(scale=st.tuples(*[st.floats(0.7, 1.3)] * 3))
def test_pid_cost_gradient_is_finite_and_matches_central_differences(scale):
    v = jnp.array([500.0, 1e4, 0.01]) * jnp.array(scale)
    g = np.asarray(_PID_G(v))
    assert np.all(np.isfinite(g)), g
    if not bool(_PID_OK(v)):  # the loop did not converge: finiteness is all that is promised
        return
    _matches_fd(_PID_F, v, g, rel_step=1e-4)


def _matches_fd(f, v, g, rel_step):
    """Compared as relative sensitivities d log(cost) / d log(gain). A sensitivity 1e-5
    of the largest (the PID's Kd: 4e-5 against 5 for Kp and Ki) is at the level of the
    adaptive solver's tolerance, where the finite difference is noise: hence `abs`."""
    sens = np.asarray(g) * np.asarray(v)
    tol = max(1e-6, 2e-5 * float(np.max(np.abs(sens))))
    for i in range(len(v)):
        h = rel_step * float(v[i])
        e = jnp.zeros(len(v)).at[i].set(h)
        fd = (float(f(v + e)) - float(f(v - e))) / (2 * h)
        assert sens[i] == pytest.approx(fd * float(v[i]), rel=2e-3, abs=tol), (i, sens, fd * float(v[i]))


@pytest.mark.slow  # about 50 s
@settings(max_examples=4, **SETTINGS)
@given(scale=st.tuples(*[st.floats(0.7, 1.3)] * 4))
def test_proposed_revised_cost_gradient_is_finite_and_matches_central_differences(scale):
    f, g, ok = _PROPOSED
    v = jnp.array([500.0, 300.0, 15.0, 150.0]) * jnp.array(scale)
    gv = np.asarray(g(v))
    assert np.all(np.isfinite(gv)), gv
    if not bool(ok(v)):
        return
    _matches_fd(f, v, gv, rel_step=1e-3)


def _proposed_cost():
    c = ej.make_controller("proposed-revised", NOMINAL)
    cost = _cost(c, ["kappa1", "kappa2", "omega2", "omega3"])
    return (jax.jit(lambda v: cost(v)[0]), jax.jit(jax.grad(lambda v: cost(v)[0])), jax.jit(lambda v: cost(v)[1]))


_PROPOSED = _proposed_cost()


# ---- a sweep's member is the single run of the same configuration --------------------------
@settings(max_examples=3, **SETTINGS)
@given(gains=st.lists(_around(ej.PID().gains(), ("Kp", "Ki"), 0.3), min_size=3, max_size=3),
       masses=st.lists(st.floats(0.8, 1.2), min_size=3, max_size=3), ref=references())
def test_sweep_member_equals_the_single_run(gains, masses, ref):
    params = {"Kp": np.array([g["Kp"] for g in gains]), "Ki": np.array([g["Ki"] for g in gains]),
              "m": float(NOMINAL.m) * np.array(masses)}
    t1 = 0.3
    r = sweep(NOMINAL, ej.PID(), params, ref, t1, chunk_size=3, progress=False, with_margins=False)
    for i in range(3):
        s = ej.simulate(NOMINAL.replace(m=float(params["m"][i])),
                        ej.PID().with_gains({"Kp": float(params["Kp"][i]), "Ki": float(params["Ki"][i])}), ref, t1)
        assert int(r.result[i]) == s.result
        for k in (*ERRORS, "max_abs_u"):
            a, b = float(r.metrics[k][i]), s.metrics[k]
            assert not math.isnan(a)
            if math.isinf(b):
                assert a == b, k
            else:
                # vmapped arithmetic rounds differently; the adaptive step sequence then
                # differs at the solver's tolerance (see tests/test_sweep.py)
                assert a == pytest.approx(b, abs=1e-6 if k == "max_abs_u" else 2e-9), k
