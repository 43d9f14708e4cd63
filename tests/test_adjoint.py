"""`ehsjax.ExponentialAdjoint` (ehsjax/_batch/_adjoint.py): the tuning gradient by the loop's
continuous adjoint. Its forward values are `rollout`'s; its gradients agree with central
differences and with reverse mode through the solver, plain, under vmap and at the
saturated filter point; its matrix exponential is scipy's; bad input is refused."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import tuning_cost

import ehsjax as ej
from ehsjax._batch._tune import TUNE_OPTIONS, tune
from ehsjax._designs import make_controller
from ehsjax._batch._adjoint import _balancing, _expm, _nodes

ADJ = ej.ExponentialAdjoint()
GRAD_OPTIONS = ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-11, atol=1e-11), bounds=ej.Bounds(enabled=False))


def _central(f, v, rel):
    h = rel * np.abs(np.asarray(v))
    return np.array([(float(f(v.at[i].add(h[i]))) - float(f(v.at[i].add(-h[i])))) / (2 * h[i])
                     for i in range(v.shape[0])])


def _pair(plant, controller, names, t1, options=GRAD_OPTIONS):
    """The log-tracking cost and its gradient by the adjoint, and the cost by reverse mode."""
    f_adj = tuning_cost(plant, controller, names, t1, options, adjoint=ADJ)
    f_rev = tuning_cost(plant, controller, names, t1, options)
    return jax.jit(lambda v: f_adj(v)[0]), jax.jit(lambda v: f_rev(v)[0])


def test_forward_values_are_the_rollouts():
    plant = ej.ehs_preset("paper")
    f_adj, f_rev = _pair(plant, make_controller("proposed-revised", plant), ["kappa1", "omega2"], 0.2, TUNE_OPTIONS)
    v = jnp.array([500.0, 15.0])
    assert float(f_adj(v)) == pytest.approx(float(f_rev(v)), rel=1e-12)


def test_pid_gradient_matches_central_differences_and_reverse_mode():
    plant = ej.ehs_preset("paper")
    # over 0.4 s: the piston's reversal at t = 0.5 s is where this loop's adjoint is least
    # accurate (measured on the benchmarks page)
    f_adj, f_rev = _pair(plant, ej.PID(), ["Kp", "Ki", "Kd"], 0.4)
    v = jnp.array([500.0, 1e4, 0.01])
    g = np.asarray(jax.jit(jax.grad(f_adj))(v))
    g_rev = np.asarray(jax.jit(jax.grad(f_rev))(v))
    fd = _central(f_rev, v, 1e-4)
    assert np.all(np.isfinite(g)) and np.all(fd != 0)
    np.testing.assert_allclose(g, fd, rtol=2e-3)
    np.testing.assert_allclose(g, g_rev, rtol=2e-3)


@pytest.fixture(scope="module")
def proposed():
    plant = ej.ehs_preset("paper")
    names = ["kappa1", "kappa2", "omega2", "omega3", "gamma2"]
    f_adj, f_rev = _pair(plant, make_controller("proposed-revised", plant), names, 0.3)
    return f_adj, f_rev, jnp.array([500.0, 300.0, 15.0, 150.0, 3000.0])


def test_proposed_gradient_matches_central_differences():
    """Every default gain of proposed-revised over 1 s at tune's tolerances: relative
    sensitivities d log(cost) / d log(gain) to 1e-3 of the largest (measured: 6e-5)."""
    from ehsjax._batch._tune import DEFAULT_PARAMS

    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    f_adj, f_rev = _pair(plant, c, list(DEFAULT_PARAMS), 1.0, TUNE_OPTIONS)
    v = jnp.array([float(c.gains()[n]) for n in DEFAULT_PARAMS])
    g = np.asarray(jax.jit(jax.grad(f_adj))(v)) * np.asarray(v)
    fd = _central(f_rev, v, 1e-4) * np.asarray(v)
    assert np.all(np.isfinite(g)) and np.max(np.abs(fd)) > 0.1
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-3 * np.max(np.abs(fd)))


@pytest.mark.slow
def test_gradient_under_vmap_equals_single(proposed):
    f_adj, _, v = proposed
    vs = jnp.stack([v, v * jnp.array([1.1, 0.9, 1.2, 0.8, 1.0])])
    gb = jax.jit(jax.vmap(jax.grad(f_adj)))(vs)
    g1 = jax.jit(jax.grad(f_adj))(vs[1])
    np.testing.assert_allclose(gb[1], g1, rtol=1e-8, atol=1e-10 * float(jnp.max(jnp.abs(g1))))


@pytest.mark.slow
def test_a_shorter_step_moves_the_gradient_towards_reverse_mode(proposed):
    """Over the first 0.3 s the step-2 filter's saturation makes d/dkappa2 the adjoint's
    least accurate sensitivity (0.47 % of the largest at the default step, measured); a
    quarter of the step lowers that error."""
    _, f_rev, v = proposed
    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    names = ["kappa1", "kappa2", "omega2", "omega3", "gamma2"]
    g_rev = np.asarray(jax.jit(jax.grad(f_rev))(v)) * np.asarray(v)
    err = {}
    for dt in (2.5e-4, 6.25e-5):
        f = tuning_cost(plant, c, names, 0.3, GRAD_OPTIONS, adjoint=ej.ExponentialAdjoint(dt))
        g = np.asarray(jax.jit(jax.grad(lambda v: f(v)[0]))(v)) * np.asarray(v)
        err[dt] = np.max(np.abs(g - g_rev)) / np.max(np.abs(g_rev))
    assert err[6.25e-5] < err[2.5e-4] < 1e-2, err


@pytest.mark.slow
def test_gradient_finite_at_the_saturated_filter_point():
    """Where the step-2 command filter sits exactly at its limit (test_tune.SATURATED_POINT):
    finite, and within 1 % of the largest of reverse mode's sensitivities (measured 0.44 %:
    d/dkappa2, whose filter sits on the limit's kink)."""
    from test_tune import SATURATED_POINT

    from ehsjax._batch._params import resolve
    from ehsjax._batch._tune import DEFAULT_PARAMS, rollout_terms
    from ehsjax._loop._options import metric_grid

    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    spec, t1 = tuple(resolve(plant, c, list(DEFAULT_PARAMS))), 0.5
    ts = jnp.asarray(metric_grid(t1, 5e-4))

    def cost(adjoint):
        def f(lv):
            return jnp.log(rollout_terms(plant, c, spec, jnp.exp(lv), ej.paper_reference(), t1, ts, TUNE_OPTIONS,
                                         TUNE_OPTIONS.windows(t1)[0], adjoint=adjoint)[0])

        return jax.jit(jax.grad(f))

    lv = jnp.log(jnp.asarray(SATURATED_POINT))
    g, g_rev = np.asarray(cost(ADJ)(lv)), np.asarray(cost(None)(lv))
    assert np.all(np.isfinite(g)), g
    np.testing.assert_allclose(g, g_rev, rtol=0, atol=1e-2 * np.max(np.abs(g_rev)))


def test_matrix_exponential_is_scipys():
    """`_expm(m, c)` is the exponential of the block matrix `[[m, 0], [c, 0]]`."""
    rng = np.random.default_rng(3)
    n, k = 6, 3
    ms = [rng.normal(size=(n, n)) * s for s in (1e-3, 0.3, 2.0, 40.0)]
    ms.append(np.diag([-3e4, -1.0, 0.0, 2.0, -50.0, -7.0]) * 5e-4 + 0.01 * rng.normal(size=(n, n)))
    ms.append(np.zeros((n, n)))
    cs = [rng.normal(size=(k, n)) * s for s in (1e-3, 0.3, 2.0, 40.0, 1.0, 0.0)]
    e, f = (np.asarray(x) for x in _expm(jnp.asarray(np.stack(ms)), jnp.asarray(np.stack(cs))))
    for i, (m, c) in enumerate(zip(ms, cs, strict=True)):
        g = np.zeros((n + k, n + k))
        g[:n, :n], g[n:, :n] = m, c
        want = scipy.linalg.expm(g)
        tol = 1e-12 * max(1.0, np.max(np.abs(want)))
        np.testing.assert_allclose(e[i], want[:n, :n], rtol=1e-9, atol=tol)
        np.testing.assert_allclose(f[i], want[n:, :n], rtol=1e-9, atol=tol)
        np.testing.assert_allclose(want[:n, n:], 0.0, atol=0)


def test_badly_scaled_exponential_is_balanced_and_scipys():
    """A batch similar to well-scaled matrices by a diagonal spanning 1e-5..1e5 (as the
    loop's Jacobians in the scaled state are): `_balancing` undoes most of the scaling
    (1-norm back within 4x of the well-scaled one's, from ~1e5x), and the exponential
    still equals scipy's."""
    rng = np.random.default_rng(5)
    n, k = 8, 3
    well = rng.normal(size=(4, n, n)) * 0.5 - 2.0 * np.eye(n)
    scale = 10.0 ** np.linspace(-5, 5, n)
    ms = well * scale[None, None, :] / scale[None, :, None]
    cs = rng.normal(size=(4, k, n)) * scale[None, None, :] * 1e-3
    norm = lambda a: np.max(np.sum(np.abs(a), axis=-2))  # noqa: E731
    d = np.asarray(_balancing(jnp.asarray(ms)))
    balanced = ms * d[None, None, :] / d[None, :, None]
    assert norm(ms) > 1e4 * norm(well)
    assert norm(balanced) < 4.0 * norm(well)
    e, f = (np.asarray(x) for x in _expm(jnp.asarray(ms), jnp.asarray(cs)))
    for i in range(4):
        g = np.zeros((n + k, n + k))
        g[:n, :n], g[n:, :n] = ms[i], cs[i]
        want = scipy.linalg.expm(g)
        np.testing.assert_allclose(e[i], want[:n, :n], rtol=1e-8, atol=1e-13 * np.max(np.abs(want[:n, :n])))
        np.testing.assert_allclose(f[i], want[n:, :n], rtol=1e-8, atol=1e-13 * np.max(np.abs(want[n:, :n])))


def test_node_grid_holds_every_sample_and_no_longer_step():
    ts = np.array([0.0, 1e-3, 1.5e-3, 4e-3])
    nodes, gauss, idx = _nodes(ts, 4e-4)
    np.testing.assert_array_equal(nodes[idx], ts)
    assert np.max(np.diff(nodes)) <= 4e-4 + 1e-15 and nodes[0] == 0.0
    g = gauss.reshape(-1, 2)
    np.testing.assert_allclose(g.mean(axis=1), 0.5 * (nodes[1:] + nodes[:-1]))
    np.testing.assert_allclose(g[:, 1] - g[:, 0], np.diff(nodes) / np.sqrt(3.0))
    nodes2, _, idx2 = _nodes(np.array([0.01, 0.02]), 1.0)
    assert nodes2.tolist() == [0.0, 0.01, 0.02] and idx2.tolist() == [1, 2]


@pytest.mark.parametrize("dt", [0.0, -1e-4, float("nan"), float("inf"), True, "1e-4", None])
def test_bad_step_is_refused(dt):
    with pytest.raises(ValueError, match="dt"):
        ej.ExponentialAdjoint(dt)


@pytest.mark.parametrize("block", [0, -3, 2.5, True, "64", None])
def test_bad_block_is_refused(block):
    with pytest.raises(ValueError, match=f"block={block!r}"):
        ej.ExponentialAdjoint(block=block)


def test_gradient_does_not_depend_on_the_block():
    """Blocks of 7 (the front padded with empty intervals) and one block of every
    interval: the same gradient to rounding; the Jacobians' and exponentials' memory grows
    with the block, not with the horizon."""
    plant = ej.ehs_preset("paper")
    v = jnp.array([500.0, 1e4])
    compiled = {}
    for block, t1 in ((7, 0.1), (10**6, 0.1), (7, 0.4), (10**6, 0.4)):
        f = tuning_cost(plant, ej.PID(), ["Kp", "Ki"], t1, TUNE_OPTIONS, adjoint=ej.ExponentialAdjoint(block=block))
        compiled[block, t1] = jax.jit(jax.grad(lambda v, f=f: f(v)[0])).lower(v).compile()
    g7, g_all = np.asarray(compiled[7, 0.1](v)), np.asarray(compiled[10**6, 0.1](v))
    assert np.all(np.isfinite(g7)) and np.all(g7 != 0)
    np.testing.assert_allclose(g_all, g7, rtol=1e-10)
    temp = {key: c.memory_analysis().temp_size_in_bytes for key, c in compiled.items()}
    # the states kept at the Gauss points grow with the horizon in either case; the
    # Jacobians and exponentials only with one block of every interval
    assert temp[10**6, 0.4] - temp[10**6, 0.1] > 4 * (temp[7, 0.4] - temp[7, 0.1])


def test_bad_adjoint_and_traced_sample_times_are_refused():
    plant = ej.ehs_preset("paper")
    with pytest.raises(ValueError, match="adjoint="):
        tune(plant, ej.PID(), ["Kp"], t1=0.1, steps=1, adjoint="reverse")
    from ehsjax._batch._params import resolve
    from ehsjax._batch._tune import rollout_terms

    spec = tuple(resolve(plant, ej.PID(), ["Kp"]))

    def f(ts):
        return rollout_terms(plant, ej.PID(), spec, jnp.array([500.0]), ej.paper_reference(), 0.1, ts, TUNE_OPTIONS,
                             (0.05, 0.1), adjoint=ADJ)[0]

    with pytest.raises(ValueError, match="concrete"):
        jax.jit(f)(jnp.linspace(0.0, 0.1, 11))
    with pytest.raises(ValueError, match="increasing"):
        f(jnp.array([0.0, 0.05, 0.05, 0.1]))


def test_tune_records_how_its_gradient_was_obtained():
    plant = ej.ehs_preset("paper")
    res = tune(plant, ej.PID(), ["Kp", "Ki"], t1=0.2, steps=2, learning_rate=0.1)  # the default: ADJ
    assert res.meta["gradient"] == ADJ.describe()
    assert "continuous adjoint" in res.meta["gradient"] and "0.00025 s" in res.meta["gradient"]
    res_rev = tune(plant, ej.PID(), ["Kp", "Ki"], t1=0.2, steps=2, learning_rate=0.1,
                   adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=50))
    assert res_rev.meta["gradient"] == "reverse mode through the solver (diffrax.RecursiveCheckpointAdjoint)"
    # the same descent, to the adjoint's accuracy
    np.testing.assert_allclose(res.history["cost"], res_rev.history["cost"], rtol=1e-3)
