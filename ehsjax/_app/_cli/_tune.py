"""`ehsjax tune`: gradient-based gain tuning through the simulated closed loop."""

from __future__ import annotations

import numpy as np

from ..._batch._generalise import evaluate_generalisation
from ..._batch._tune import DEFAULT_PARAMS, TUNE_OPTIONS, CostWeights, tune
from ..._certificate import certify
from ..._loop._options import check_horizon
from .._io import write_figure, write_json
from .._tables import format_evaluation
from ._common import CLIError, add_common, add_solver, options_from, setup

HELP = "gradient-based gain tuning through the rollout, against (72)"


def add_arguments(p):
    add_common(p, default_controller="proposed-revised")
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


def _certificate_lines(controller, tuned, plant):
    cert0 = certify(controller, plant, rescale=False)
    cert1 = certify(tuned, plant, rescale=False)
    d1 = cert1.to_dict()
    box = all(c["holds"] for c in d1["conditions"] if c["name"] != "observer" and c.get("applicable", True))
    m0, m1 = cert0.to_dict()["observer_margin_best_Q"], d1["observer_margin_best_Q"]
    holds = m1 is not None and m1 > 0
    print(f"box conditions of (72) (kappa_k > 1, 2 omega_k - 7 - iota > 0, lambda_k > 0): "
          f"{'kept' if box else 'VIOLATED'}")
    print(f"observer condition of (72): best-Q margin {m0:.4g} (initial) -> {m1:.4g} (tuned): "
          f"{'holds' if holds else 'does NOT hold'}"
          + ("" if holds else " (it cannot, see `ehsjax certify`: (72) is structurally infeasible)"))
    return {"initial_observer_margin_best_Q": m0, "tuned_observer_margin_best_Q": m1, "all_hold": d1["all_hold"]}


def run(args) -> int:
    if not str(args.out).endswith(".json"):
        raise CLIError(f"--out must end in .json; got {args.out!r}")
    if args.steps <= 0:
        raise CLIError(f"--steps must be positive; got {args.steps}")
    if args.starts <= 0:
        raise CLIError(f"--starts must be positive; got {args.starts}")
    t1 = check_horizon(args.t1)
    plant, controller, ref = setup(args)
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    options = options_from(args, TUNE_OPTIONS)
    weights = CostWeights(tracking=1.0, effort=args.w_effort, chattering=args.w_chattering, margin=args.w_margin)
    print(f"ehsjax tune: {args.controller!r} on preset {args.preset!r}, tuning {names}, t1 = {t1:g} s, "
          f"{args.steps} steps x {args.starts} start(s)")
    res = tune(plant, controller, names, ref, t1, steps=args.steps, starts=args.starts, seed=args.seed,
               learning_rate=args.lr, weights=weights, options=options, log=print)
    tuned = controller.with_gains(res.best_gains)
    print()
    print("tuned gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in res.best_gains.items()))
    cert = _certificate_lines(controller, tuned, plant) if controller.observer_design() is not None else None
    ev = None
    if not args.no_evaluate:
        print("\ngeneralisation (steady RMS error):")
        ev = evaluate_generalisation(plant, controller, tuned, t1, options=options_from(args))
        print(format_evaluation(ev))
    doc = {
        "controller": args.controller,
        "preset": args.preset,
        "gains": res.best_gains,
        "initial_gains": {n: float(v) for n, v in zip(res.names, res.initial[0], strict=True)},
        "certificate": cert,
        "meta": res.meta,
        "history": {k: np.asarray(v).tolist() for k, v in res.history.items()},
        "evaluation": ev,
        "usage": f"ehsjax simulate --controller {args.controller} --gains {args.out} --out run.npz",
    }
    write_json(args.out, doc)
    print(f"wrote {args.out} (a gains file: {doc['usage']})")
    if args.plot:
        from .._plot import fig_tune_history

        write_figure(args.plot, fig_tune_history(res))
        print(f"wrote {args.plot}")
    return 0
