"""Where one solver step's time goes, for one configuration and for a vmapped batch.

    python benchmarks/step_cost.py [--quick] [--loop proposed-revised] [--methods dopri8,tsit5]
        [--dt 1e-5] [--steps 10000] [--batch 64] [--batch-steps 2000] [--repeat 3] [--json OUT]

Every variant integrates the same closed loop (the flat scaled vector `z = y / S`,
with `S` from `plant.state_scale()` and `controller.state_scale(plant, reference)`,
right-hand side `ehsjax.vector_field`) over the same number of fixed steps `dt`, so
the time per step of each variant is comparable; each row adds one piece of what
`ehsjax.simulate` and `ehsjax.sweep` do per step:

- `rhs pytree`: `ehsjax.vector_field` on the `(plant state, controller state)`
  pytree, jitted, in a `lax.fori_loop` (per evaluation);
- `rhs flat scaled`: the same behind the flat scaled wrapper (unravel `z * S`,
  ravel, divide by `S`);
- `stages (own RK)`: a hand-written fixed-step Runge-Kutta with the method's
  tableau in a `lax.fori_loop`: stage count x RHS and the stage sums, nothing else;
- `diffrax fixed`: `diffrax.diffeqsolve`, `ConstantStepSize`, final state only, no event;
- `+ step-size control`: `PIDController` (error estimate, norm, step proposal) with
  `dtmin = dtmax = dt`: the same steps, all accepted;
- `+ metric grid`: saving `(e, u)` on the 1e-4 s metric grid (`SubSaveAt(ts, fn)`:
  dense interpolation and one controller evaluation per grid point);
- `(+ step-size control) + a grid point every step`: the same saving with one grid
  point per step (the density of the adaptive runs, whose steps are near 1e-4 s):
  the price of one saved point;
- `+ event`: the divergence event on the plant state and the error (no controller
  evaluation);
- `ehsjax.simulate` / `ehsjax.sweep`: the package's own call with `Solver(method, dt)`
  (fixed step): its rollout is the `+ event` row, plus, for `simulate`, the 1e-3 s
  trajectory and diagnostics.

The batch rows `vmap` the same functions over `--batch` configurations (gains
+-20 % around the defaults, seeded) on one device; `ehsjax.sweep` runs them as the
package does (chunks split over all local devices with `pmap`), and once on one
device. Times are medians of `--repeat` interleaved warm rounds; wall
(`perf_counter`) and CPU (`process_time`) are both reported, in microseconds per
step (single) and per configuration-step (batch).
"""

from __future__ import annotations

import argparse
import sys

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from _common import (
    LOOPS,
    SWEPT,
    check_json_path,
    emit,
    interleaved,
    log,
    machine_record,
    make_loop,
    median,
    sample_gains,
)
from jax.flatten_util import ravel_pytree

import ehsjax as ej
import ehsjax.lowlevel as lowlevel

SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}
E_BOUND = 1.0  # m, as ehsjax.Bounds


# ---- the loop in flat scaled coordinates (public pieces only) ------------------------------
def flat_loop(plant, controller, reference):
    """`(z0, field(t, z), e_and_u(t, z), diverged(t, z))` of the loop in `z = y / S`."""
    y0 = (plant.initial_state(), controller.init(plant, reference))
    flat0, unravel = ravel_pytree(y0)
    S = ravel_pytree((plant.state_scale(), controller.state_scale(plant, reference)))[0]
    p = int(np.size(plant.initial_state()))
    args = (plant, controller, reference)

    def field(t, z):
        return ravel_pytree(ej.vector_field(t, unravel(z * S), args))[0] / S

    def e_and_u(t, z):
        xp, cs = unravel(z * S)
        u, _ = controller(t, xp, cs, plant, reference)
        return jnp.stack([plant.to_strict_feedback(xp)[0] - reference(t)[0], u])

    def diverged(t, z):
        xp = z[:p] * S[:p]
        e = plant.to_strict_feedback(xp)[0] - reference(t)[0]
        return plant.diverged(xp) | ~jnp.all(jnp.isfinite(z)) | ~(jnp.abs(e) <= E_BOUND)

    return flat0 / S, field, e_and_u, diverged


def rhs_pytree_loop(plant, controller, reference, n_eval):
    y0 = (plant.initial_state(), controller.init(plant, reference))
    args = (plant, controller, reference)

    def body(i, y):
        dy = ej.vector_field(i * 1e-6, y, args)
        return jax.tree_util.tree_map(lambda a, b: a + 1e-12 * b, y, dy)

    return jax.lax.fori_loop(0, n_eval, body, y0)


def rhs_flat_loop(plant, controller, reference, n_eval):
    z0, field, _, _ = flat_loop(plant, controller, reference)
    return jax.lax.fori_loop(0, n_eval, lambda i, z: z + 1e-12 * field(i * 1e-6, z), z0)


def own_rk(plant, controller, reference, method, dt, n_steps):
    """Fixed-step explicit RK with the method's Butcher tableau, first-same-as-last."""
    tab = SOLVERS[method].tableau
    A = [np.asarray(r, dtype=np.float64) for r in tab.a_lower]
    c = np.concatenate([[0.0], np.asarray(tab.c, dtype=np.float64)])
    b = np.asarray(tab.b_sol, dtype=np.float64)
    z0, field, _, _ = flat_loop(plant, controller, reference)

    def body(i, carry):
        z, k1 = carry
        t = i * dt
        ks = [k1]
        for s, row in enumerate(A):
            zi = z + dt * sum(float(a) * ks[j] for j, a in enumerate(row) if a != 0.0)
            ks.append(field(t + c[s + 1] * dt, zi))
        z1 = z + dt * sum(float(bj) * ks[j] for j, bj in enumerate(b) if bj != 0.0)
        return z1, ks[-1]  # the last stage is f(t + dt, z1)

    z, _ = jax.lax.fori_loop(0, n_steps, body, (z0, field(0.0, z0)))
    return z


def diffrax_variant(plant, controller, reference, method, dt, n_steps, level, grid_dt=1e-4):
    """level 0: fixed; 1: + step-size control; 2: + saving (e, u) every `grid_dt`; 3: + event."""
    z0, field, e_and_u, diverged = flat_loop(plant, controller, reference)
    t1 = n_steps * dt
    if level >= 1:
        ctrl = diffrax.PIDController(rtol=1e-3, atol=1e-3, dtmin=dt, dtmax=dt, force_dtmin=True)
    else:
        ctrl = diffrax.ConstantStepSize()
    subs = [diffrax.SubSaveAt(t1=True)]
    if level >= 2:
        ts = jnp.asarray(ej.metric_grid(t1, grid_dt))
        subs.append(diffrax.SubSaveAt(ts=ts, fn=lambda t, z, args: e_and_u(t, z)))
    event = diffrax.Event(lambda t, z, args, **kw: diverged(t, z)) if level >= 3 else None
    sol = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, z, args: field(t, z)), SOLVERS[method](), 0.0, t1, dt, z0,
                              saveat=diffrax.SaveAt(subs=subs), stepsize_controller=ctrl, event=event,
                              max_steps=n_steps + 16, throw=False)
    return sol.ys[0][-1], sol.stats["num_steps"]


LEVELS = {"diffrax fixed": 0, "+ step-size control": 1, "+ metric grid": 2, "+ event": 3}
GRID_EVERY_STEP = "(+ step-size control) + a grid point every step"


def variants(method, dt, n_steps):
    """`{row: (function of (plant, controller, reference), evaluations or steps it runs)}`."""
    tab = SOLVERS[method].tableau
    n_stage = len(tab.a_lower)  # new stage evaluations per step (the first is the last of the step before)
    out = {
        "rhs pytree": (lambda p, c, r: rhs_pytree_loop(p, c, r, n_steps), n_steps),
        "rhs flat scaled": (lambda p, c, r: rhs_flat_loop(p, c, r, n_steps), n_steps),
        "stages (own RK)": (lambda p, c, r: own_rk(p, c, r, method, dt, n_steps), n_steps),
    }
    for name, level in LEVELS.items():
        out[name] = ((lambda p, c, r, lv=level: diffrax_variant(p, c, r, method, dt, n_steps, lv)[0]), n_steps)
    # the adaptive runs of the backstepping loops take steps near 1e-4 s, about one
    # metric point per step: this row prices one saved point
    out[GRID_EVERY_STEP] = ((lambda p, c, r: diffrax_variant(p, c, r, method, dt, n_steps, 2, grid_dt=dt)[0]),
                            n_steps)
    return out, n_stage


def single_fns(plant, controller, reference, method, dt, n_steps):
    vs, n_stage = variants(method, dt, n_steps)
    fns = {k: eqx.filter_jit(f) for k, (f, _) in vs.items()}
    calls = {k: (lambda f=f: f(plant, controller, reference)) for k, f in fns.items()}
    t1 = n_steps * dt
    opts = ej.Options(solver=ej.Solver(method, dt=dt))
    calls["ehsjax.simulate"] = lambda: ej.simulate(plant, controller, reference, t1=t1, options=opts)
    return calls, n_stage


def batch_fns(plant, controller, reference, method, dt, n_steps, names, values):
    vs, _ = variants(method, dt, n_steps)
    spec = lowlevel.resolve(plant, controller, names)
    v = jnp.asarray(values)

    def batched(f):
        @eqx.filter_jit
        def run(p, c, r, v):
            def one(row):
                pp, cc = lowlevel.configure(p, c, spec, row)
                return f(pp, cc, r)
            return jax.vmap(one)(v)
        return run

    calls = {k: (lambda g=batched(f): g(plant, controller, reference, v)) for k, (f, _) in vs.items()}
    t1 = n_steps * dt
    opts = ej.Options(solver=ej.Solver(method, dt=dt))
    params = {k: np.asarray(values[:, j]) for j, k in enumerate(names)}
    kw = dict(t1=t1, options=opts, chunk_size=len(values), progress=None, with_margins=False)
    devs = jax.local_devices()
    calls[f"ehsjax.sweep ({len(devs)} devices, pmap)"] = lambda: ej.sweep(plant, controller, params, reference, **kw)
    if len(devs) > 1:
        calls["ehsjax.sweep (1 device)"] = lambda: ej.sweep(plant, controller, params, reference, devices=devs[:1],
                                                            **kw)
    return calls


def table(meas, n_units, n_stage, per):
    rows = []
    for k, m in meas.items():
        w, c = median(m["wall_s"]), median(m["cpu_s"])
        rows.append({"row": k, f"us_per_{per}_wall": w / n_units * 1e6, f"us_per_{per}_cpu": c / n_units * 1e6,
                     "warm_wall_s": w, "warm_cpu_s": c, "first_call_s": m["first_s"],
                     "warm_wall_s_all": m["wall_s"], "warm_cpu_s_all": m["cpu_s"]})
    by = {r["row"]: r for r in rows}
    for key in ("wall", "cpu"):
        f = f"us_per_{per}_{key}"
        rhs = by["rhs flat scaled"][f]
        by["rhs flat scaled"][f"stages_x_rhs_{key}_us"] = n_stage * rhs
    return rows


def breakdown(rows, n_stage, per, key):
    """Increments between consecutive rows, in us per step (or configuration-step)."""
    by = {r["row"]: r[f"us_per_{per}_{key}"] for r in rows}
    out = {
        f"rhs x {n_stage} stages": n_stage * by["rhs flat scaled"],
        "stage sums and loop (own RK - stages x rhs)": by["stages (own RK)"] - n_stage * by["rhs flat scaled"],
        "diffrax's step machinery (diffrax fixed - own RK)": by["diffrax fixed"] - by["stages (own RK)"],
        "step-size control": by["+ step-size control"] - by["diffrax fixed"],
        "saving on the metric grid": by["+ metric grid"] - by["+ step-size control"],
        "event": by["+ event"] - by["+ metric grid"],
        "total (+ event row)": by["+ event"],
        "one saved metric point (grid point every step - step-size control)":
            by[GRID_EVERY_STEP] - by["+ step-size control"],
    }
    return out


def print_table(title, rows, per, bd_wall, bd_cpu):
    log(f"\n{title}")
    log(f"{'row':44s} {'us/' + per + ' wall':>16s} {'cpu':>10s}")
    for r in rows:
        log(f"{r['row']:44s} {r[f'us_per_{per}_wall']:16.2f} {r[f'us_per_{per}_cpu']:10.2f}")
    log("breakdown (us):")
    for k in bd_wall:
        log(f"  {k:56s} wall {bd_wall[k]:8.2f}  cpu {bd_cpu[k]:8.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="Dopri8 only, 4000 steps single, 16 x 1000 batched, 1 round")
    ap.add_argument("--loop", default="proposed-revised", choices=list(LOOPS))
    ap.add_argument("--methods", default=None, help="default dopri8,tsit5 (--quick: dopri8)")
    ap.add_argument("--dt", type=float, default=1e-5, help="fixed step [s]")
    ap.add_argument("--steps", type=int, default=None, help="steps of the single runs (default 10000)")
    ap.add_argument("--batch", type=int, default=None, help="configurations of the batch (default 64)")
    ap.add_argument("--batch-steps", type=int, default=None, help="steps of the batched runs (default 2000)")
    ap.add_argument("--repeat", type=int, default=None, help="warm rounds (default 3; --quick 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    q = a.quick
    methods = (a.methods or ("dopri8" if q else "dopri8,tsit5")).split(",")
    n_single = a.steps or (4000 if q else 10000)
    n_batch = a.batch or (16 if q else 64)
    n_bsteps = a.batch_steps or (1000 if q else 2000)
    repeat = a.repeat if a.repeat is not None else (1 if q else 3)
    plant, controller, reference = make_loop(a.loop)
    names = SWEPT[a.loop]
    params = sample_gains(controller, names, n_batch, a.seed)
    values = np.stack([params[k] for k in names], axis=1)
    out = {
        "command": " ".join(["python benchmarks/step_cost.py", *(sys.argv[1:] if argv is None else argv)]),
        "machine": machine_record(),
        "settings": {"loop": a.loop, "plant_controller": LOOPS[a.loop], "dt": a.dt, "single_steps": n_single,
                     "batch": n_batch, "batch_steps": n_bsteps, "swept": names, "spread": 0.2, "seed": a.seed,
                     "repeat": repeat, "metric_dt": ej.DEFAULT_OPTIONS.metric_dt, "state": "flat z = y / S",
                     "statistic": "median of the warm rounds, rows interleaved within each round"},
        "methods": {},
    }
    for method in methods:
        log(f"[{method}] single: {n_single} steps of {a.dt:g} s")
        calls, n_stage = single_fns(plant, controller, reference, method, a.dt, n_single)
        meas = interleaved(calls, repeat, label=f"{method} single")
        sim = meas["ehsjax.simulate"]["out"]
        rows_s = table(meas, n_single, n_stage, "step")
        bd_s = {k: breakdown(rows_s, n_stage, "step", k) for k in ("wall", "cpu")}
        print_table(f"{method}, one configuration ({n_stage} new stage evaluations per step)", rows_s, "step",
                    bd_s["wall"], bd_s["cpu"])
        log(f"[{method}] batch: {n_batch} configurations x {n_bsteps} steps")
        calls = batch_fns(plant, controller, reference, method, a.dt, n_bsteps, names, values)
        meas_b = interleaved(calls, repeat, label=f"{method} batch")
        rows_b = table(meas_b, n_batch * n_bsteps, n_stage, "configuration_step")
        bd_b = {k: breakdown(rows_b, n_stage, "configuration_step", k) for k in ("wall", "cpu")}
        print_table(f"{method}, vmap over {n_batch} configurations", rows_b, "configuration_step", bd_b["wall"],
                    bd_b["cpu"])
        out["methods"][method] = {
            "new_stage_evaluations_per_step": n_stage,
            "single": {"rows": rows_s, "breakdown_us_per_step": bd_s, "simulate_result": sim.result,
                       "simulate_steps": sim.stats["num_steps"]},
            "batch": {"rows": rows_b, "breakdown_us_per_configuration_step": bd_b},
        }
    emit(out, a.json)


if __name__ == "__main__":
    main()
