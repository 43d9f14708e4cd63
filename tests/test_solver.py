"""The solver options of the loops: stability limits behind the step cap, and bad input."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._loop._options import _SOLVERS, REAL_STABILITY_BOUNDARY


def _real_boundary(method):
    solver = _SOLVERS[method]()

    def amp(x):
        term = diffrax.ODETerm(lambda t, y, a: a * y)
        state = solver.init(term, 0.0, 1.0, jnp.array(1.0), x)
        y1 = solver.step(term, 0.0, 1.0, jnp.array(1.0), x, state, made_jump=False)[0]
        return jnp.abs(y1)

    xs = jnp.linspace(-8.0, 0.0, 8001) + 1e-12
    r = np.asarray(jax.jit(jax.vmap(amp))(xs))
    return -float(xs[np.argmax(r <= 1.0 + 1e-12)])


@pytest.mark.parametrize("method", sorted(REAL_STABILITY_BOUNDARY))
def test_real_stability_boundary_of_each_explicit_method(method):
    # The cap uses a value at or inside the computed limit (rounded down to 0.01).
    b = _real_boundary(method)
    assert b - 0.01 <= REAL_STABILITY_BOUNDARY[method] <= b + 1e-9


def test_step_cap_from_the_fastest_controller_rate():
    s = ej.Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9)
    assert s.caps_step
    assert float(s.step_cap(1e4)) == pytest.approx(0.9 * 5.16e-4)
    assert float(ej.Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9, dtmax=1e-4).step_cap(1e4)) == pytest.approx(1e-4)
    assert not np.isfinite(float(s.step_cap(0.0)))  # no stiff controller state: no cap
    assert not ej.Solver("dopri8", dt=1e-5).caps_step  # fixed step
    assert not ej.Solver("kvaerno5", dt=1e-7, rtol=1e-6, atol=1e-6).caps_step  # implicit
    assert "step_cap" in s.describe()


def test_controller_stiffness_is_the_filter_rate():
    from ehsjax._loop._continuous import scaled_terms, controller_stiffness
    from ehsjax._loop._state import initial, packing

    plant = ej.ehs_preset("paper")
    c = ej.make_controller("proposed-revised", plant)
    ref = ej.paper_reference()
    pack = packing(plant, c, ref, True)
    field = scaled_terms(pack)[0]
    z0 = pack.scale(initial(plant, c, ref))
    import equinox as eqx

    rate = float(eqx.filter_jit(lambda z, a: controller_stiffness(field, z, a, 4))(z0, (plant, c, ref, pack.S)))
    assert rate == pytest.approx(1.0 / float(np.min(np.asarray(c.tau))), rel=1e-9)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, True, "0.9", float("nan")])
def test_bad_stability_fraction(bad):
    with pytest.raises(ValueError, match="stability_fraction"):
        ej.Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9, stability_fraction=bad)


def _stall_pair():
    """proposed-revised (finishes) and the literal design (its steps collapse), vmapped."""
    import jax
    from ehsjax._loop._continuous import rollout
    from ehsjax._loop._options import metric_grid

    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    t1 = 0.02
    ts = jnp.asarray(metric_grid(t1, 1e-4))
    lit = ej.paper_proposed()
    rev = ej.make_controller("proposed-revised", plant)
    # Same structure: the literal gains in the revised controller's pytree.
    names = [n for n in rev.gains() if n in lit.gains() and n != "iota"]
    lit_as_rev = rev.with_gains({n: lit.gains()[n] for n in names})
    both = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), rev, lit_as_rev)
    return plant, ref, t1, ts, both, rollout


def test_a_collapsing_run_stops_early_as_stalled_per_member():
    import equinox as eqx
    import jax

    plant, ref, t1, ts, both, rollout = _stall_pair()
    budget = ej.DEFAULT_SOLVER.steps_budget(t1)

    @eqx.filter_jit
    def run(cs):
        def one(c):
            _, em, code, stats = rollout(plant, c, ref, t1, None, ts)
            return code, stats["num_steps"], em
        return eqx.filter_vmap(one)(cs)

    code, steps, em = run(both)
    code, steps = np.asarray(code), np.asarray(steps)
    assert code[0] == 0, (code, steps)
    assert code[1] == 4, (code, steps)  # stalled, not a budget exhausted
    assert steps[1] < budget / 4
    assert "stalled" in ej.RESULT_CODES[4]
    from ehsjax._core._metrics import compute_metrics

    m = compute_metrics(ts, em[1][:, 0], em[1][:, 1], code[1], steady=(0.01, t1))
    assert not bool(m["success"]) and float(m["max_abs_error_steady"]) == np.inf


@pytest.mark.slow
def test_without_the_guard_the_collapsing_run_goes_on():
    import jax

    plant, ref, t1, ts, both, rollout = _stall_pair()
    lit = jax.tree_util.tree_map(lambda a: a[1], both)
    guarded = ej.simulate(plant, lit, t1=t1)
    assert guarded.result == 4 and not guarded.metrics["success"]
    n = guarded.stats["num_steps"]
    free = ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9, stall_rate=None, max_steps=2 * n))
    run = ej.simulate(plant, lit, t1=t1, options=free)
    assert run.result in (1, 2) and run.stats["num_steps"] > n


def test_stall_guard_in_a_plain_diffeqsolve():
    """Usable by anyone: y' = -y / (1 - t)^2 ... near t = 1 the steps collapse."""
    guard = ej.StallGuard(diffrax.PIDController(rtol=1e-8, atol=1e-8), rate=1e5, window=1e-3, after=0.0)
    term = diffrax.ODETerm(lambda t, y, a: jnp.sin(1.0 / (1.0 - t) ** 2) / (1.0 - t) ** 2 * jnp.ones_like(y))
    sol = diffrax.diffeqsolve(term, diffrax.Tsit5(), 0.0, 1.0, 1e-3, jnp.ones(2), stepsize_controller=guard,
                              max_steps=10**6, throw=False)
    assert sol.result == diffrax.RESULTS.dt_min_reached
    assert int(sol.stats["num_steps"]) < 10**5
    ok = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, a: -y), diffrax.Tsit5(), 0.0, 1.0, 1e-3, jnp.ones(2),
                             stepsize_controller=guard, max_steps=10**5, throw=False)
    assert ok.result == diffrax.RESULTS.successful


@pytest.mark.parametrize("field,bad", [("stall_rate", 0.0), ("stall_rate", float("inf")), ("stall_window", -1.0),
                                       ("stall_after", float("nan")), ("stall_rate", True)])
def test_bad_stall_settings(field, bad):
    with pytest.raises(ValueError, match=field):
        ej.Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9, **{field: bad})
    with pytest.raises(ValueError, match="rate"):
        ej.StallGuard(diffrax.PIDController(rtol=1e-8, atol=1e-8), rate=-1.0)
