"""Whether a continuous adjoint pays for the tuning gradient: the gradient of a
steady-window tracking cost in 7 gains of `proposed-revised`, by the adjoint ODE
solved backwards at its own loose tolerance, against reverse mode through the solver
(discretise-then-optimise, what `tune` uses) and against central differences.

The cost is the integral form of the tuning cost, `J = log(mean of e^2 over
[t1/2, t1])`, with the mean taken as a quadrature state `q' = e^2` integrated by the
solver on `[t1/2, t1]`. The forward solve (the package's default solver and
tolerances, on the scaled states `z = y / S`) keeps its dense output; the backward
solve integrates `lambda' = -(df/dz)^T lambda - a dq'/dz` (`a = dJ/dq(t1) = 1/q`)
and `mu' = -lambda^T df/dtheta` from `t1` to 0, reading `z(t)` from the forward
dense output, with diffrax's Tsit5 at `--adjoint-rtol` and the step capped at 0.9 of
its real-axis stability limit over the Jacobian's fastest rate at `t = 0`. The
gradient is `mu(0) + lambda(0)^T dz0/dtheta`.

    python benchmarks/continuous_adjoint.py --t1 1 --repeat 3 --json docs/continuous_adjoint.json
"""

from __future__ import annotations

import argparse

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

import ehsjax as ej
from _common import SWEPT, check_json_path, emit, interleaved, log, machine_record, make_loop
from ehsjax.lowlevel import configure, resolve

TSIT5_BOUNDARY = 3.5  # real-axis stability limit of Tsit5 (ehsjax's table)


def build(loop: str):
    plant, controller, reference = make_loop(loop)
    names = list(SWEPT[loop])
    spec = tuple(resolve(plant, controller, names))
    g = controller.gains()
    v0 = jnp.array([float(g[n]) for n in names])

    def parts(v):
        p, c = configure(plant, controller, spec, v)
        y0 = (p.initial_state(), c.init(p, reference))
        S, unravel = ravel_pytree((p.state_scale(), c.state_scale(p, reference)))
        z0 = ravel_pytree(y0)[0] / S

        def f(t, z):
            dy = ej.vector_field(t, unravel(z * S), (p, c, reference))
            return ravel_pytree(dy)[0] / S

        def e(t, z):
            xp = unravel(z * S)[0]
            return p.to_strict_feedback(xp)[0] - reference(t)[0]

        return z0, f, e

    return names, v0, parts


def forward(parts, v, t1, dense: bool):
    """`(J, forward solutions)`: the cost on the default solver, two segments so that the
    quadrature starts exactly at t1/2."""
    sv = ej.DEFAULT_SOLVER
    z0, f, e = parts(v)
    ctrl = diffrax.PIDController(rtol=sv.rtol, atol=sv.atol)
    solver = ej.StateMajorDopri8()
    # the dense output keeps every step's stages: a budget sized to this loop's steps
    # (about 7 500 per simulated second at the default tolerance), not the package's
    kw = dict(stepsize_controller=ctrl, max_steps=int(20_000 * t1) + 5_000 if dense else sv.steps_budget(t1),
              throw=False,
              saveat=diffrax.SaveAt(t1=True, dense=dense))
    s1 = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, z, a: f(t, z)), solver, 0.0, t1 / 2, sv.dt, z0, **kw)
    za = s1.ys[-1]

    def g(t, w, a):
        z = w[:-1]
        return jnp.concatenate([f(t, z), (e(t, z) ** 2)[None]])

    w0 = jnp.concatenate([za, jnp.zeros(1)])
    s2 = diffrax.diffeqsolve(diffrax.ODETerm(g), solver, t1 / 2, t1, sv.dt, w0, **kw)
    q = s2.ys[-1, -1]
    ok = (s1.result == diffrax.RESULTS.successful) & (s2.result == diffrax.RESULTS.successful)
    return jnp.where(ok, jnp.log(q / (t1 / 2)), jnp.nan), (s1, s2)


def adjoint_gradient(parts, v, t1, rtol: float, cap: float):
    J, (s1, s2) = forward(parts, v, t1, dense=True)
    z0, f, e = parts(v)
    n = z0.shape[0]
    q = s2.ys[-1, -1]
    a = 1.0 / q  # dJ/dq(t1)

    def f_theta(t, z, vv):
        return parts(vv)[1](t, z)

    def back(sol, with_source):
        def rhs(t, s, args):
            lam, mu = s[:n], s[n:]
            z = sol.evaluate(t)[:n]
            _, vjp = jax.vjp(lambda zz, vv: f_theta(t, zz, vv), z, v)
            dz, dv = vjp(lam)
            if with_source:
                dz = dz + a * jax.grad(lambda zz: e(t, zz) ** 2)(z)
            return jnp.concatenate([-dz, -dv])

        return rhs

    def solve_back(sol, ta, tb, s0, with_source):
        ctrl = diffrax.PIDController(rtol=rtol, atol=rtol, dtmax=cap)
        out = diffrax.diffeqsolve(diffrax.ODETerm(back(sol, with_source)), diffrax.Tsit5(), ta, tb, -1e-6, s0,
                                  stepsize_controller=ctrl, max_steps=2_000_000, throw=False)
        return out.ys[-1], out.stats["num_steps"]

    s_end = jnp.zeros(n + v.shape[0])
    s_mid, n2 = solve_back(s2, t1, t1 / 2, s_end, True)
    s_0, n1 = solve_back(s1, t1 / 2, 0.0, s_mid, False)
    lam0, mu0 = s_0[:n], s_0[n:]
    _, vjp0 = jax.vjp(lambda vv: parts(vv)[0], v)
    grad = mu0 + vjp0(lam0)[0]
    return J, grad, n1 + n2


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop", default="proposed-revised", choices=["proposed-revised"])
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--adjoint-rtol", default="1e-4,1e-6")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    check_json_path(args.json)
    names, v0, parts = build(args.loop)
    t1 = args.t1
    doc = {"machine": machine_record(), "loop": args.loop, "t1": t1, "gains": names,
           "forward_solver": ej.DEFAULT_SOLVER.describe(), "rows": {}}
    z0, f, _ = parts(v0)
    rate = float(np.max(np.abs(np.linalg.eigvals(np.asarray(jax.jacfwd(lambda z: f(0.0, z))(z0))))))
    cap = 0.9 * TSIT5_BOUNDARY / rate
    doc["backward_step_cap"] = {"fastest_rate_of_the_jacobian_at_t0_per_s": rate, "cap_s": cap,
                                "fewest_backward_steps_the_cap_allows": t1 / cap}
    fwd = jax.jit(lambda v: forward(parts, v, t1, dense=False)[0])
    rev = jax.jit(jax.value_and_grad(lambda v: forward(parts, v, t1, dense=False)[0]))
    rtols = [float(x) for x in args.adjoint_rtol.split(",")]
    adjs = {rt: jax.jit(lambda v, rt=rt: adjoint_gradient(parts, v, t1, rt, cap)) for rt in rtols}
    fns = {"forward": lambda: fwd(v0), "reverse": lambda: rev(v0),
           **{rt: (lambda rt=rt: adjs[rt](v0)) for rt in rtols}}
    res = interleaved(fns, args.repeat, "gradient")
    best = {k: (min(r["cpu_s"]), min(r["wall_s"])) for k, r in res.items()}
    J, (cpu_f, wall_f) = res["forward"]["out"], best["forward"]
    (_, g_rev), (cpu_r, wall_r) = res["reverse"]["out"], best["reverse"]
    # central differences, relative step 1e-4 per gain
    h = 1e-4 * np.abs(np.asarray(v0))
    g_fd = np.array([(float(fwd(v0.at[i].add(h[i]))) - float(fwd(v0.at[i].add(-h[i])))) / (2 * h[i])
                     for i in range(len(names))])

    def rel_diff(g):
        return float(np.max(np.abs(np.asarray(g) - g_fd)) / np.max(np.abs(g_fd)))

    doc["rows"]["forward (the cost, default solver)"] = {"cpu_s": cpu_f, "wall_s": wall_f, "J": float(J)}
    doc["rows"]["reverse mode through the solver"] = {
        "cpu_s": cpu_r, "wall_s": wall_r, "over_forward_cpu": cpu_r / cpu_f,
        "max_rel_diff_vs_central_differences": rel_diff(g_rev)}
    for rt in rtols:
        (_, g_adj, nb), (cpu_a, wall_a) = res[rt]["out"], best[rt]
        doc["rows"][f"continuous adjoint, backward Tsit5 at rtol {rt:.0e}"] = {
            "cpu_s": cpu_a, "wall_s": wall_a, "over_forward_cpu": cpu_a / cpu_f, "backward_steps": int(nb),
            "max_rel_diff_vs_central_differences": rel_diff(g_adj),
            "relative_sensitivities": (np.asarray(g_adj) * np.asarray(v0)).tolist()}
        log(f"adjoint rtol {rt:g}: {cpu_a:.3f} s CPU ({cpu_a / cpu_f:.2f}x forward), {int(nb)} backward steps, "
            f"rel diff vs FD {rel_diff(g_adj):.2e}")
    doc["central_differences_relative_sensitivities"] = (g_fd * np.asarray(v0)).tolist()
    doc["timing"] = f"best of {args.repeat} warm rounds, the four calls interleaved"
    emit(doc, args.json)


if __name__ == "__main__":
    main()
