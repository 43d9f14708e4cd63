"""Sub-commands beyond `simulate` (registered by `ehsjax._cli`)."""

from __future__ import annotations

import numpy as np


def cmd_reproduce(args) -> int:
    from ._cli import _solver_from
    from ._closed_loop import check_horizon
    from ._presets import load_gains, load_plant_overrides
    from ._reference import SineSumReference
    from ._reproduce import format_table, run_reproduce

    t1 = check_horizon(args.t1)
    gains = load_gains(args.gains) if args.gains else None
    overrides = load_plant_overrides(args.plant) if args.plant else None
    ref = SineSumReference.from_json(args.reference) if args.reference else None
    print(f"ehsjax reproduce: preset {args.preset!r}, t1 = {t1:g} s, writing to {args.out}/")
    metrics = run_reproduce(args.out, args.preset, t1, gains, overrides, ref, _solver_from(args),
                            figures=not args.no_figures)
    print()
    print(format_table(metrics))
    print(f"\nwrote {args.out}/metrics.json" + ("" if args.no_figures else " and figures fig2-fig9 (PNG)"))
    return 0


def cmd_sweep(args) -> int:
    from ._cli import CLIError, _atomic_write, _setup, _solver_from
    from ._closed_loop import check_horizon
    from ._metrics import METRIC_NAMES, RESULT_CODES
    from ._sweep import grid, parse_range, random_samples, sweep

    if not args.param:
        raise CLIError("give at least one --param name=lo:hi:count")
    if not str(args.out).endswith(".npz"):
        raise CLIError(f"--out must end in .npz; got {args.out!r}")
    if args.metric not in METRIC_NAMES or args.metric == "success":
        raise CLIError(f"--metric must be one of {[m for m in METRIC_NAMES if m != 'success']}; got {args.metric!r}")
    if args.top <= 0:
        raise CLIError(f"--top must be positive; got {args.top}")
    t1 = check_horizon(args.t1)
    plant, controller, ref = _setup(args)
    ranges = [parse_range(t) for t in args.param]
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise CLIError(f"a parameter is given twice: {names}")
    if args.random is not None:
        if args.random <= 0:
            raise CLIError(f"--random must be a positive count; got {args.random}")
        params = random_samples({n: (lo, hi) for n, lo, hi, _ in ranges}, args.random, args.seed, log=args.log)
    else:
        params = grid({n: (lo, hi, c) for n, lo, hi, c in ranges}, log=args.log)
    res = sweep(plant, controller, params, ref, t1, solver=_solver_from(args), chunk_size=args.chunk_size)
    res.meta["preset"] = args.preset
    _atomic_write(args.out, res.save, ".npz")
    ok = int(np.sum(res.result == 0))
    print(f"{res.n} configurations of {controller.name!r} on preset {args.preset!r}: {ok} succeeded")
    for code in sorted(set(res.result.tolist()) - {0}):
        print(f"  {int(np.sum(res.result == code))} x code {code}: {RESULT_CODES[code]}")
    print(f"best {args.top} by {args.metric}:")
    cols = names + [m for m in METRIC_NAMES if m != "success"]
    print("  " + " ".join(f"{c:>14s}" for c in cols))
    for row in res.best(args.metric, args.top):
        print("  " + " ".join(f"{row[c]:14.4g}" for c in cols))
    if res.margins:
        print("(72) margins per configuration saved as margin_* arrays")
    m = res.meta
    print(f"(solver {m['solver']}; t1={t1:g} s; steady window {m['steady_window']}; metrics on a "
          f"{m['metric_dt']:g} s grid; chunks of {m['chunk_size']} on {len(m['devices'])} device(s); "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")
    if args.plot:
        from ._plot import fig_sweep

        fig = fig_sweep(res, args.metric)
        _atomic_write(args.plot, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")
        print(f"wrote {args.plot}")
    print(f"wrote {args.out}")
    return 0


def cmd_certify(args) -> int:
    import json

    from ._certificate import certify, format_table
    from ._cli import CLIError, _atomic_write, _setup

    if not args.controller.startswith("proposed"):
        raise CLIError(f"the certificate (72) is for the proposed controller; got --controller {args.controller!r}")
    plant, controller, _ = _setup(args)
    bounds = None
    if args.bounds:
        from ._presets import load_json_object

        bounds = load_json_object(args.bounds, "bounds")
    if not (0 < args.lambda0 < 1):
        raise CLIError(f"--lambda0 must be in (0, 1); got {args.lambda0}")
    cert = certify(controller, plant, bounds=bounds, lambda0=args.lambda0)
    print(f"Stability certificate (72) for {controller.name!r} on preset {args.preset!r}")
    print(format_table(cert))
    if args.json:
        d = cert.to_dict()
        d.update(preset=args.preset, controller=args.controller, gains=controller.gains())
        _atomic_write(args.json, lambda tmp: open(tmp, "w").write(json.dumps(d, indent=2)), ".json")
        print(f"wrote {args.json}")
    return 0


def cmd_tune(args) -> int:
    import json

    from ._certificate import certify
    from ._cli import CLIError, _atomic_write, _setup, _solver_from
    from ._closed_loop import check_horizon
    from ._tune import CostWeights, evaluate_generalisation, format_evaluation, tune

    if not str(args.out).endswith(".json"):
        raise CLIError(f"--out must end in .json; got {args.out!r}")
    if args.steps <= 0:
        raise CLIError(f"--steps must be positive; got {args.steps}")
    if args.starts <= 0:
        raise CLIError(f"--starts must be positive; got {args.starts}")
    t1 = check_horizon(args.t1)
    plant, controller, ref = _setup(args)
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    solver = _solver_from(args)
    weights = CostWeights(tracking=1.0, effort=args.w_effort, chattering=args.w_chattering, margin=args.w_margin)
    print(f"ehsjax tune: {args.controller!r} on preset {args.preset!r}, tuning {names}, t1 = {t1:g} s, "
          f"{args.steps} steps x {args.starts} start(s)")
    res = tune(plant, controller, names, ref, t1, steps=args.steps, starts=args.starts, seed=args.seed,
               learning_rate=args.lr, weights=weights, solver=solver)
    tuned = controller.with_gains(res.best_gains)
    cert0 = certify(controller, plant, rescale=False)
    cert1 = certify(tuned, plant, rescale=False)
    print()
    print("tuned gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in res.best_gains.items()))
    print(f"box conditions of (72) (kappa_k > 1, 2 omega_k - 7 - iota > 0, lambda_k > 0): "
          f"{'kept' if all(c['holds'] for c in cert1.to_dict()['conditions'] if c['name'] != 'observer' and c.get('applicable', True)) else 'VIOLATED'}")
    m0, m1 = cert0.to_dict()["observer_margin_best_Q"], cert1.to_dict()["observer_margin_best_Q"]
    print(f"observer condition of (72): best-Q margin {m0:.4g} (initial) -> {m1:.4g} (tuned): "
          f"{'holds' if m1 is not None and m1 > 0 else 'does NOT hold'}"
          + ("" if m1 is not None and m1 > 0 else " (it cannot, see `ehsjax certify`: (72) is structurally infeasible)"))
    ev = None
    if not args.no_evaluate:
        print("\ngeneralisation (steady RMS error):")
        ev = evaluate_generalisation(plant, controller, tuned, t1, solver=solver)
        print(format_evaluation(ev))
    doc = {
        "controller": args.controller,
        "preset": args.preset,
        "gains": res.best_gains,
        "initial_gains": {n: float(v) for n, v in zip(res.names, res.initial[0], strict=True)},
        "certificate": {"initial_observer_margin_best_Q": m0, "tuned_observer_margin_best_Q": m1,
                        "all_hold": cert1.to_dict()["all_hold"]},
        "meta": res.meta,
        "history": {k: np.asarray(v).tolist() for k, v in res.history.items()},
        "evaluation": ev,
        "usage": f"ehsjax simulate --controller {args.controller} --gains {args.out} --out run.npz",
    }
    _atomic_write(args.out, lambda tmp: open(tmp, "w").write(json.dumps(doc, indent=2)), ".json")
    print(f"wrote {args.out} (a gains file: {doc['usage']})")
    if args.plot:
        from ._plot import fig_tune_history

        fig = fig_tune_history(res)
        _atomic_write(args.plot, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")
        print(f"wrote {args.plot}")
    return 0


def register(sub, add_common, add_solver):
    from ._reproduce import DEFAULT_T1

    p = sub.add_parser("reproduce", help="Section 5: PID, BSC and the proposed controller, metrics and figures")
    add_common(p, controllers=False)
    add_solver(p)
    p.add_argument("--out", default="reproduce_out", help="output folder (default reproduce_out)")
    p.add_argument("--t1", type=float, default=DEFAULT_T1, help=f"horizon [s] (default {DEFAULT_T1:g})")
    p.add_argument("--no-figures", action="store_true", help="metrics only")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("sweep", help="batched gain / parameter sweep in one compiled call")
    add_common(p)
    add_solver(p)
    p.add_argument("--param", action="append", default=[], help="name=lo:hi:count (repeatable)")
    p.add_argument("--log", action="store_true", help="log-spaced grid / log-uniform samples")
    p.add_argument("--random", type=int, default=None, help="N random samples in the box instead of a grid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--t1", type=float, default=2.0)
    p.add_argument("--chunk-size", type=int, default=64)
    p.add_argument("--metric", default="rms_error_steady", help="metric to rank by")
    p.add_argument("--top", type=int, default=5)
    p.add_argument("--out", required=True)
    p.add_argument("--plot", default=None, help="heatmap PNG (first two parameters)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("certify", help="stability conditions (72), Gamma1, Gamma2, C (69), Tc (70), bound (71)")
    add_common(p)
    p.add_argument("--bounds", default=None, help="JSON of the bounds the paper leaves unknown (see docs)")
    p.add_argument("--lambda0", type=float, default=0.5)
    p.add_argument("--json", default=None)
    p.set_defaults(func=cmd_certify)

    from ._tune import DEFAULT_PARAMS

    p = sub.add_parser("tune", help="gradient-based gain tuning through the rollout, against (72)")
    add_common(p)
    p.set_defaults(controller="proposed-revised")
    add_solver(p)
    p.add_argument("--params", default=",".join(DEFAULT_PARAMS), help="comma-separated gain names")
    p.add_argument("--steps", type=int, default=15)
    p.add_argument("--t1", type=float, default=2.0)
    p.add_argument("--starts", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lr", type=float, default=0.1, help="Adam learning rate on log-gains")
    p.add_argument("--w-effort", type=float, default=0.0)
    p.add_argument("--w-chattering", type=float, default=0.01)
    p.add_argument("--w-margin", type=float, default=1.0)
    p.add_argument("--no-evaluate", action="store_true", help="skip the held-out / perturbed-plant table")
    p.add_argument("--out", required=True)
    p.add_argument("--plot", default=None)
    p.set_defaults(func=cmd_tune)

    from ._montecarlo import register_montecarlo

    register_montecarlo(sub, add_common, add_solver)
