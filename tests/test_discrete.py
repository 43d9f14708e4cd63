"""The digital controller's step (`discretize`, ehsjax/_loop/_discrete.py): the
discretisation methods, the sampled loop that runs the step with delay / quantisation /
noise / saturation, and bad input. The exported artefact is tested in tests/test_export.py,
the sample-rate search in tests/test_sample_rate.py."""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DIGITAL_BITS as BITS
from helpers import DIGITAL_LIM as LIM
from helpers import DIGITAL_TS as TS
from helpers import PAPER_PLANT as PLANT
from helpers import run_step

import ehsjax as ej
from ehsjax._controller._base import AbstractController
from ehsjax._loop._discrete import discretize
from ehsjax._loop._sampled import simulate_sampled


def _step_jit():
    return eqx.filter_jit(lambda d, c, y, k: d.step(c, y, k))


def _y_sequence(n, seed=0):
    """A plausible measured output sequence around the reference (0.25 m +- noise)."""
    rng = np.random.default_rng(seed)
    return 0.25 + 0.01 * np.sin(np.arange(n) * 0.05) + 1e-5 * rng.standard_normal(n)




# ---- the step ------------------------------------------------------------------------
def test_euler_loop_runs_exactly_the_forward_euler_law():
    """simulate_sampled(controller_update="euler") computes u_k and c_{k+1} = c_k + Ts c'
    from the controller's own law at every sample (what the loop did before the digital
    controller existed)."""
    c = ej.make_controller("proposed-revised", PLANT)
    Ts = 1e-4  # forward Euler of the 1e-4 s command filters needs Ts < 2e-4 s
    s = simulate_sampled(PLANT, c, None, 0.01, Ts, controller_update="euler")
    assert s.result == 0
    ref = PLANT.default_reference() if hasattr(PLANT, "default_reference") else None
    ref = ej.paper_reference() if ref is None else ref
    cs = s.samples["controller_state"]
    n = len(s.samples["t"])
    law = jax.jit(lambda t, x, st: c(t, x, st, PLANT, ref))
    for k in range(n - 1):
        st = jax.tree_util.tree_map(lambda a: a[k], cs)
        x = jnp.asarray(s.samples["x"][k]).at[0].set(s.samples["y_meas"][k])
        u, rates = law(k * Ts, x, st)
        assert float(u) == pytest.approx(float(s.samples["u"][k]), rel=1e-14, abs=1e-14)
        nxt = jax.tree_util.tree_map(lambda a, d: a + Ts * d, st, rates)
        got = jax.tree_util.tree_map(lambda a: a[k + 1], cs)
        for a, b in zip(jax.tree_util.tree_leaves(nxt), jax.tree_util.tree_leaves(got), strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-300)


class _Linear(AbstractController):
    """A user's controller with purely linear internal dynamics x' = A x + B y, u = C x."""

    name: ClassVar[str] = "linear-user"
    reads_output_only: ClassVar[bool] = True
    A: jax.Array
    B: jax.Array
    C: jax.Array
    declare: bool = eqx.field(static=True, default=True)

    def init(self, plant, reference):
        return {"x": jnp.array([0.1, -0.2, 0.05])}

    def __call__(self, t, x, state, plant, reference):
        y = x[0]
        return self.C @ state["x"], {"x": self.A @ state["x"] + self.B * y}

    def linear_parts(self, plant, reference):
        return {"x": self.A} if self.declare else {}


def _linear_user(declare=True):
    A = jnp.array([[-300.0, 80.0, 0.0], [-80.0, -300.0, 40.0], [0.0, 0.0, -2500.0]])
    return _Linear(A, jnp.array([1.0, 2.0, 3e3]), jnp.array([1.0, -1.0, 0.5]), declare=declare)


def test_zoh_of_a_linear_part_is_the_continuous_solution_at_the_samples():
    Ts = 1e-3  # Ts * 2500 = 2.5: forward Euler of the fast mode is unstable here
    ctrl = _linear_user()
    ys = _y_sequence(20)
    d = discretize(ctrl, PLANT, None, Ts, method="zoh")
    _, c_end = run_step(d, ys)

    def f(t, x, args):
        return ctrl.A @ x + ctrl.B * args

    x = jnp.array([0.1, -0.2, 0.05])
    for y in ys:  # y held over each sample, solved by diffrax to 1e-13
        sol = diffrax.diffeqsolve(diffrax.ODETerm(f), diffrax.Dopri8(), 0.0, Ts, Ts / 50, x, args=jnp.asarray(y),
                                  stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-16),
                                  max_steps=100_000)
        x = sol.ys[-1]
    np.testing.assert_allclose(np.asarray(c_end["controller"]["x"]), np.asarray(x), rtol=1e-10)
    # Euler on the same sequence is far off (unstable fast mode), and a controller that
    # declares no linear part gets Euler from "zoh"
    e = discretize(ctrl, PLANT, None, Ts, method="euler")
    _, c_eu = run_step(e, ys)
    assert np.max(np.abs(np.asarray(c_eu["controller"]["x"]) - np.asarray(x))) > 1e3 * np.max(np.abs(x))
    z = discretize(_linear_user(declare=False), PLANT, None, Ts, method="zoh")
    _, c_z = run_step(z, ys)
    np.testing.assert_array_equal(np.asarray(c_z["controller"]["x"]), np.asarray(c_eu["controller"]["x"]))


def test_zoh_of_the_adrc_observer_is_exact_with_y_and_u_held():
    Ts = 1e-3
    adrc = ej.make_controller("adrc", PLANT)
    d = discretize(adrc, PLANT, None, Ts, method="zoh")
    ys = _y_sequence(5)
    c = d.init()
    step = _step_jit()
    for k, y in enumerate(ys):
        z0 = c["controller"]["z"]
        u, c = step(d, c, jnp.asarray(y), k)
        b0 = adrc._b0(jnp.asarray(y), z0, PLANT)

        def f(t, z, args):
            return adrc._eso_rate(args, z, b0, u)

        sol = diffrax.diffeqsolve(diffrax.ODETerm(f), diffrax.Dopri8(), 0.0, Ts, Ts / 100, z0, args=jnp.asarray(y),
                                  stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-3),
                                  max_steps=100_000)
        np.testing.assert_allclose(np.asarray(c["controller"]["z"]), np.asarray(sol.ys[-1]), rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("name", [pytest.param("pid", marks=pytest.mark.slow), pytest.param("bsc", marks=pytest.mark.slow),
                                  "proposed-revised", pytest.param("adrc", marks=pytest.mark.slow)])
def test_vmap_over_designs_equals_a_loop(name):
    base = ej.make_controller(name, PLANT)
    g0 = base.gains()
    key = {"pid": "Kp", "bsc": "kappa1", "proposed-revised": "kappa1", "adrc": "omega_c"}[name]
    ctrls = [base.with_gains({key: g0[key] * f}) for f in (0.8, 1.0, 1.3)]
    ds = [discretize(c, PLANT, None, 5e-4, method="zoh") for c in ctrls]
    d0 = ds[0]
    y0 = 0.24 if d0.output_only else PLANT.initial_state().at[0].set(0.24)
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *ds)

    def three(d):
        c = d.init()
        us = []
        for k in range(3):
            u, c = d.step(c, y0, k)
            us.append(u)
        return jnp.stack(us), c

    vu, vc = eqx.filter_jit(eqx.filter_vmap(three))(stacked)
    for i, d in enumerate(ds):
        lu, lc = eqx.filter_jit(three)(d)
        np.testing.assert_allclose(np.asarray(vu[i]), np.asarray(lu), rtol=1e-12)
        for a, b in zip(jax.tree_util.tree_leaves(lc), jax.tree_util.tree_leaves(vc), strict=True):
            np.testing.assert_allclose(np.asarray(b[i]), np.asarray(a), rtol=1e-12, atol=1e-300)


@pytest.mark.slow
def test_gradient_through_the_discretised_step_is_finite_and_matches_differences():
    base = ej.make_controller("proposed-revised", PLANT)
    ys = jnp.asarray(_y_sequence(30))

    def cost(tau2, delta):
        c = eqx.tree_at(lambda m: (m.tau, m.delta), base, (base.tau.at[0].set(tau2), delta))
        d = discretize(c, PLANT, None, 1e-3, method="zoh")  # Gamma = f(tau, delta) through expm

        def body(cs, inp):
            k, y = inp
            u, cs = d.step(cs, y, k)
            return cs, u

        _, us = jax.lax.scan(body, d.init(), (jnp.arange(ys.shape[0]), ys))
        return jnp.mean((us * 1e-2) ** 2)

    x = (jnp.asarray(3e-4), jnp.asarray(1500.0))
    g = jax.jit(jax.grad(cost, argnums=(0, 1)))(*x)
    assert all(np.isfinite(np.asarray(v)) for v in g)
    f = jax.jit(cost)
    # central differences: the tau2 one is round-off limited (0.1 % at h = 1e-8)
    for i, (h, rel) in enumerate(((1e-8, 3e-3), (1e-2, 1e-6))):
        xp = list(x)
        xm = list(x)
        xp[i] = x[i] + h
        xm[i] = x[i] - h
        fd = (float(f(*xp)) - float(f(*xm))) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=rel), (i, float(g[i]), fd)
        assert abs(fd) > 0


# ---- the sampled loop on the step ------------------------------------------------------
def test_sampled_loop_with_delay_quantisation_noise_and_saturation(digital_run):
    c, s = digital_run
    Ts, lim, bits = TS, LIM, BITS
    assert s.result == 0
    sm = s.samples
    lsb = 0.5 / (2**bits - 1)
    codes = sm["y_meas"] / lsb
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)  # on the quantiser's grid
    # noise then quantisation (saturating at the range's ends): within lsb/2 + 6 sigma
    y_in = np.clip(sm["x"][:, 0], 0.0, 0.5)
    assert np.all(np.abs(sm["y_meas"] - y_in) <= lsb / 2 + 6 * 2e-5)
    assert np.all(np.abs(sm["u"]) <= lim)
    assert np.any(np.abs(sm["u"]) == lim)  # the limit is active here
    assert sm["u_applied"][0] == 0.0
    np.testing.assert_array_equal(sm["u_applied"][1:], sm["u"][:-1])  # one-sample delay
    assert s.meta["quantisation"]["bits"] == bits and s.meta["delay_samples"] == 1
    # the step reproduces the loop's u_k from the loop's own measurements
    d = discretize(c, PLANT, None, Ts, method="zoh", delay=1, u_limit=lim)
    us, _ = run_step(d, sm["y_meas"])
    np.testing.assert_allclose(us, sm["u"], rtol=1e-12)


@pytest.mark.parametrize(
    "kw, named",
    [({"Ts": 0.0}, "Ts=0.0"), ({"Ts": -1e-3}, "Ts=-0.001"), ({"Ts": 0.5, "t1": 0.2}, "Ts=0.5"),
     ({"bits": 0}, "bits=0"), ({"bits": 33}, "bits=33"), ({"bits": 16, "y_range": (0.3, 0.5)}, "y_range=(0.3"),
     ({"delay": 2}, "delay=2"), ({"delay": 1, "controller_update": "continuous"}, "delay=1"),
     ({"noise_model": "pink"}, "pink"), ({"u_limit": -1.0}, "u_limit=-1.0"), ({"controller_update": "tustin"},
                                                                              "tustin")],
)
def test_sampled_bad_input_refused_with_the_value_named(kw, named):
    args = {"Ts": 1e-3, "t1": 0.2, "controller_update": "zoh", **kw}
    with pytest.raises(ValueError, match=named.replace("(", r"\(").replace(".", r"\.")):
        simulate_sampled(PLANT, ej.PID(), None, **args)


def test_discretize_bad_input():
    with pytest.raises(ValueError, match="method='rk4'"):
        discretize(ej.PID(), PLANT, None, 1e-3, method="rk4")
    with pytest.raises(ValueError, match="Ts=0"):
        discretize(ej.PID(), PLANT, None, 0)
    with pytest.raises(ValueError, match="delay=3"):
        discretize(ej.PID(), PLANT, None, 1e-3, delay=3)
