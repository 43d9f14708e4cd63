"""ehsjax's state-major solvers (ehsjax/_loop/_state_major.py) as diffrax solvers, each
checked against diffrax's solver of the same method in plain `diffrax.diffeqsolve`: one
step, whole solves and derivatives for all four; for `StateMajorDopri8` (the default)
also dense output, pytree states, vmap, jumps, and the loops of ehsjax."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej


def _field(t, y, args):
    k = 1.0 if args is None else args
    return jnp.stack([y[1], -k * y[0] - 0.1 * y[1] + jnp.sin(3 * t) + 0.3 * jnp.tanh(5 * y[1]),
                      -50.0 * (y[2] - jnp.cos(t))])


Y0 = jnp.array([1.0, 0.0, 0.0])
PAIRS = [(ej.StateMajorDopri8, diffrax.Dopri8), (ej.StateMajorTsit5, diffrax.Tsit5),
         (ej.StateMajorDopri5, diffrax.Dopri5), (ej.StateMajorBosh3, diffrax.Bosh3)]
PAIR_IDS = [m.__name__ for m, _ in PAIRS]
TS = jnp.linspace(0.0, 6.0, 601)


def _solve(solver, y0=Y0, args=None, saveat=None, field=_field, **kw):
    kw.setdefault("stepsize_controller", diffrax.PIDController(rtol=1e-10, atol=1e-10))
    return diffrax.diffeqsolve(diffrax.ODETerm(field), solver, 0.0, 6.0, 1e-3, y0, args=args,
                               saveat=saveat or diffrax.SaveAt(ts=TS), max_steps=200_000, **kw)


@pytest.mark.parametrize("mine, theirs", PAIRS, ids=PAIR_IDS)
def test_one_step_equals_diffrax_to_rounding(mine, theirs):
    assert mine().order(None) == theirs().order(None)
    term = diffrax.ODETerm(_field)
    out = []
    for solver in (theirs(), mine()):
        state = solver.init(term, 0.0, 0.05, Y0, None)
        y1, err, dense, state, res = solver.step(term, 0.0, 0.05, Y0, None, state, False)
        y2, err2, _, _, _ = solver.step(term, 0.05, 0.1, y1, None, state, False)
        out.append((y1, err, y2, err2, solver.interpolation_cls(t0=0.0, t1=0.05, **dense).evaluate(0.0123)))
    for a, b in zip(*out):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-14)
    assert float(jnp.max(jnp.abs(out[0][1]))) > 1e-14  # an error estimate above rounding


@pytest.mark.parametrize("mine, theirs", PAIRS, ids=PAIR_IDS)
def test_solves_like_diffrax(mine, theirs):
    # Where the error estimate is at the level of rounding, the two step sequences part
    # (the step-size controller amplifies the last bits), so compare counts and values.
    ctrl = diffrax.PIDController(rtol=1e-8, atol=1e-8)
    a, b = _solve(theirs(), stepsize_controller=ctrl), _solve(mine(), stepsize_controller=ctrl)
    assert abs(int(a.stats["num_steps"]) - int(b.stats["num_steps"])) <= 0.02 * int(a.stats["num_steps"])
    np.testing.assert_allclose(np.asarray(b.ys), np.asarray(a.ys), rtol=0, atol=1e-8)


def test_dense_output_agrees_and_is_accurate():
    a, b = _solve(diffrax.Dopri8()), _solve(ej.StateMajorDopri8())
    tight = _solve(diffrax.Dopri8(), stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13))
    assert float(jnp.max(jnp.abs(b.ys - tight.ys))) < 1e-8
    assert float(jnp.max(jnp.abs(b.ys - tight.ys))) < 2 * float(jnp.max(jnp.abs(a.ys - tight.ys)))
    # Increments over an interval: evaluate(t0, t1) = y(t1) - y(t0), within one step and across.
    d = _solve(ej.StateMajorDopri8(), saveat=diffrax.SaveAt(dense=True))
    for t0, t1 in ((1.0, 1.0005), (0.5, 4.25)):
        np.testing.assert_allclose(np.asarray(d.evaluate(t0, t1)), np.asarray(d.evaluate(t1) - d.evaluate(t0)),
                                   rtol=0, atol=1e-13)


def test_pytree_state_and_vmap():
    def field(t, y, args):
        f = _field(t, jnp.concatenate([y["x"], y["z"][None]]), args)
        return {"x": f[:2], "z": f[2]}

    tree = _solve(ej.StateMajorDopri8(), y0={"x": Y0[:2], "z": Y0[2]}, field=field)
    flat = _solve(ej.StateMajorDopri8())
    np.testing.assert_allclose(np.asarray(tree.ys["x"]), np.asarray(flat.ys[:, :2]), rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.asarray(tree.ys["z"]), np.asarray(flat.ys[:, 2]), rtol=0, atol=1e-8)
    ks = jnp.array([0.8, 1.0, 1.3])
    batch = jax.vmap(lambda k: _solve(ej.StateMajorDopri8(), args=k).ys)(ks)
    for i, k in enumerate(ks):
        one = _solve(diffrax.Dopri8(), args=k).ys
        np.testing.assert_allclose(np.asarray(batch[i]), np.asarray(one), rtol=0, atol=1e-8)


def test_a_jump_re_evaluates_the_first_stage():
    # The field switches at t = 2: with jump_ts the step after the jump must not reuse the
    # previous step's last stage (evaluated before the switch).
    def field(t, y, args):
        return jnp.where(t < 2.0, -y, 3.0 - y)

    kw = dict(stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-10, jump_ts=jnp.array([2.0])),
              field=field, y0=jnp.array([1.0]), saveat=diffrax.SaveAt(ts=jnp.array([6.0])))
    b = _solve(ej.StateMajorDopri8(), **kw)
    exact = 3.0 - (3.0 - np.exp(-2.0)) * np.exp(-4.0)
    assert abs(float(b.ys[0, 0]) - exact) < 1e-9
    np.testing.assert_allclose(np.asarray(b.ys), np.asarray(_solve(diffrax.Dopri8(), **kw).ys), rtol=0, atol=1e-13)


# Every derivative mode for the default; the others share its step, so one mode each
# (the one that recomputes steps).
DERIVATIVE_CASES = ([("reverse", *PAIRS[0]), ("reverse, 8 checkpoints", *PAIRS[0]), ("direct", *PAIRS[0]),
                     ("forward", *PAIRS[0])] + [("reverse, 8 checkpoints", *p) for p in PAIRS[1:]])


@pytest.mark.parametrize("adjoint, mine, theirs", DERIVATIVE_CASES,
                         ids=[f"{m.__name__}-{a}" for a, m, _ in DERIVATIVE_CASES])
def test_derivatives_equal_diffrax(adjoint, mine, theirs):
    adj = {"reverse": diffrax.RecursiveCheckpointAdjoint(), "direct": diffrax.DirectAdjoint(),
           "reverse, 8 checkpoints": diffrax.RecursiveCheckpointAdjoint(checkpoints=8),
           "forward": diffrax.ForwardMode()}[adjoint]
    diff = jax.jacfwd if adjoint == "forward" else jax.grad

    def value(solver, k, adjoint=diffrax.RecursiveCheckpointAdjoint()):
        return jnp.sum(_solve(solver, args=k, adjoint=adjoint, saveat=diffrax.SaveAt(ts=TS[::50]),
                              stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-8)).ys[:, 0] ** 2)

    g_mine = jax.jit(diff(lambda k: value(mine(), k, adj)))(1.2)
    g_theirs = jax.jit(diff(lambda k: value(theirs(), k, adj)))(1.2)
    h, f = 1e-5, jax.jit(lambda k: value(theirs(), k))
    fd = (f(1.2 + h) - f(1.2 - h)) / (2 * h)
    assert np.isfinite(float(g_mine))
    np.testing.assert_allclose(float(g_mine), float(g_theirs), rtol=1e-6)
    np.testing.assert_allclose(float(g_mine), float(fd), rtol=1e-4)


def test_is_the_default_of_the_loops_and_agrees_with_diffrax_there():
    assert ej.DEFAULT_SOLVER.method == "dopri8"
    assert ej.DEFAULT_SOLVER.describe()["solver"] == "ehsjax.StateMajorDopri8"
    plant = ej.ehs_preset("paper")
    c = ej.make_controller("proposed-revised", plant)
    ref = ej.paper_reference()
    theirs = ej.Options(solver=ej.Solver("diffrax-dopri8", dt=1e-7, rtol=1e-9, atol=1e-9))
    assert theirs.solver.describe()["solver"] == "diffrax.Dopri8"
    a = ej.simulate(plant, c, ref, t1=0.2)
    b = ej.simulate(plant, c, ref, t1=0.2, options=theirs)
    assert a.meta["solver"]["solver"] == "ehsjax.StateMajorDopri8"
    # the same method, rounded differently (its stage sums are matrix-vector products): the step
    # sequences part after a while (measured 573 against 595 steps here, 584 against 598 with each
    # loop's operations run as separate runtime calls)
    assert abs(int(a.stats["num_steps"]) - int(b.stats["num_steps"])) <= 0.05 * int(b.stats["num_steps"])
    assert float(np.max(np.abs(np.asarray(a.error_metric) - np.asarray(b.error_metric)))) < 1e-10
