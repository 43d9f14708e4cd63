"""What several test files share: random closed-loop states, time derivatives along the
flow, a chain-plant controller, the tracking-error dynamics of the proofs, the tuning
cost, a file written for the CLI, the check that the CLI refuses an input (exit code 2,
a message naming the value), a strict JSON reader, the horizon and spec of the scenario,
falsification, robust-tuning and plant-box tests, the horizon of the result tests, the
sampled loop of the batch tests, and the digital step run over a recorded sequence.
The fixtures built from these are in conftest.py."""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import ehsjax as ej
from ehsjax._app._cli import main
from ehsjax._core._math import odd_power
from ehsjax._loop._continuous import vector_field
from ehsjax._loop._options import metric_grid
from ehsjax.lowlevel import resolve, rollout_terms


def random_state(key, plant, controller, reference, scale=0.3):
    """A random closed-loop state (plant, controller) near the initial one."""
    y0 = (plant.initial_state(), controller.init(plant, reference))
    leaves, tree = jax.tree_util.tree_flatten(y0)
    keys = jax.random.split(key, len(leaves))
    new = [leaf + scale * (1 + jnp.abs(leaf)) * jax.random.normal(k, leaf.shape) for leaf, k in zip(leaves, keys)]
    return jax.tree_util.tree_unflatten(tree, new)


def time_derivative(fn, t, y, args):
    """d/dt fn(t, y(t)) along the closed-loop flow."""
    dy = vector_field(t, y, args)
    _, dfn = jax.jvp(lambda tt, yy: fn(tt, yy), (jnp.asarray(t), y), (jnp.asarray(1.0), dy))
    return dfn


def chain_proposed(n, **kw):
    """A proposed controller for a ChainPlant of order n (NN at every step but the first)."""
    bases = [None]
    for k in range(1, n):
        c = jnp.stack([jnp.linspace(-2, 2, 5)] * (k + 1))
        bases.append(ej.GaussianRBF(tuple(range(k + 1)), c, 1.0))
    binom = [float(math.comb(n, k)) for k in range(1, n + 1)]
    args = dict(
        kappa=[4.0] * n, eta=[0.5] * n, gamma=[0.0] + [0.5] * (n - 1), lam=[0.0] + [0.1] * (n - 1),
        theta0=[0.0] + [0.5] * (n - 1), omega=[0.0] + [5.0] * (n - 1), l_coeff=binom,
        delta=20.0, sigma=1.0, bases=tuple(bases), tau=2e-3,
    )
    args.update(kw)
    return ej.Proposed(**args)


def expected_zdot(z, kappa, eta, iota, eps, g):
    """The tracking-error dynamics of the proofs, z_i' = -kappa_i z_i - eta_i z_i^iota
    + g_i z_{i+1} - g_{i-1} z_{i-1}."""
    n = z.shape[0]
    out = []
    for i in range(n):
        v = -kappa[i] * z[i] - eta[i] * odd_power(z[i], iota, eps[i])
        if i < n - 1:
            v = v + g[i] * z[i + 1]
        if i > 0:
            v = v - g[i - 1] * z[i - 1]
        out.append(v)
    return jnp.stack(out)


def zero_f(x):
    """The drift of a chain with zero `f` (a `ChainPlant(f=zero_f)`)."""
    return jnp.zeros_like(x)


def tuning_cost(plant, controller, names, t1, options, ts_dt=5e-4, adjoint=None):
    """`f(values) -> (log tracking cost, ok)` of `tune`'s rollout (`rollout_terms`) at the
    gains `names`, on the paper's reference, steady window `[t1/2, t1]`; `adjoint` as
    `rollout_terms` takes it (default: recursive checkpointing)."""
    spec = tuple(resolve(plant, controller, names))
    ts = jnp.asarray(metric_grid(t1, ts_dt))
    ref = ej.paper_reference()

    def f(v):
        tr, ef, ch, rms, ceiling, ok = rollout_terms(plant, controller, spec, v, ref, t1, ts, options, (t1 / 2, t1),
                                                   adjoint=adjoint)
        return jnp.log(tr), ok

    return f


def write_file(tmp_path, name, text) -> str:
    """`text` (str or bytes) written to `tmp_path / name`; returns the path as a string."""
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return str(p)


def listing(tmp_path) -> list[str]:
    """Every file and folder under `tmp_path`, relative to it, sorted."""
    return sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))


def refused(capsys, argv, *words) -> str:
    """Run the CLI on `argv`: it must exit with code 2 and name every one of `words` on
    stderr. Returns stderr."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    for w in words:
        assert w in err, (w, err)
    return err


# The horizon of the results of tests/test_results.py and tests/test_metrics.py (the
# `basic` fixture of conftest.py).
RESULTS_T1 = 0.2


# The scenario, falsification, robust-tuning and plant-box tests run the PID on the EHS
# (the `loop` fixture of conftest.py) over this short horizon, against this spec.
SCENARIO_T1 = 0.2  # steady window [0.1, 0.2] s
SCENARIO_SPEC = ej.Spec(e_max=4e-3, u_max=150.0)


def strict_loads(text):
    """`json.loads` that refuses the non-strict constants `NaN`, `Infinity`, `-Infinity`."""

    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")

    return json.loads(text, parse_constant=bad)


# The digital loop of tests/test_discrete.py and tests/test_export.py (the `digital_run`
# fixture of conftest.py): the paper's EHS sampled at DIGITAL_TS with an input limit and
# a quantiser of DIGITAL_BITS bits.
PAPER_PLANT = ej.ehs_preset("paper")
DIGITAL_TS, DIGITAL_LIM, DIGITAL_BITS = 1e-3, 90.0, 12


@eqx.filter_jit
def _scan(d, c, ys):
    def body(cs, inp):
        k, y = inp
        u, cs = d.step(cs, y, k)
        return cs, u

    c, us = jax.lax.scan(body, c, (jnp.arange(ys.shape[0]), ys))
    return us, c


def run_step(d, ys, c=None):
    """The step of the discretised controller `d` over a recorded sequence `ys` (one
    compiled scan); returns `(u, final controller state)`."""
    c = d.init() if c is None else c
    us, c = _scan(d, c, jnp.asarray(np.asarray(ys, np.float64)))
    return np.asarray(us), c


# The sampled (digital) loop of the batch tests (tests/test_sweep.py, tests/test_montecarlo.py):
# PID at 1 kHz with every option of the digital loop on: a one-sample delay, a 16-bit
# sensor over the stroke, uniform noise of a quarter LSB (seeded)
SAMPLED_T1 = 0.3
SAMPLED_LOOP = ej.SampledLoop(Ts=1e-3, method="euler", delay=1, bits=16, noise=2e-6, seed=3)
