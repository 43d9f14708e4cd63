"""`ehsjax tune`: gradient-based gain tuning through the simulated closed loop."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..._batch._generalise import evaluate_generalisation
from ..._batch._tune import DEFAULT_PARAMS, TUNE_OPTIONS, CostWeights, default_tune_params, tune
from ..._batch._tuning_setup import tuned_gains
from ..._certificate import certify
from .._io import check_output_path, write_figure, write_json
from .._tables import format_evaluation
from ._common import (
    CLIError,
    add_common,
    add_solver,
    check_count,
    check_memory,
    check_seed,
    check_t1,
    options_from,
    setup,
)
from ._grammar import deprecated

HELP = "gradient-based gain tuning through the rollout, against (72)"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--params", default=None,
                   help=f"comma-separated gain names (default: those of {','.join(DEFAULT_PARAMS)} the controller "
                        "has, nonzero)")
    p.add_argument("--steps", type=int, default=20, help="Adam iterations")
    p.add_argument("--t1", type=float, default=2.0, help="horizon of each rollout [s]")
    p.add_argument("--starts", type=int, default=1, help="initial guesses tuned at once")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed starts")
    p.add_argument("--learning-rate", type=float, default=0.05, help="Adam learning rate on log-gains")
    p.add_argument("--lr", type=float, dest="learning_rate", help=argparse.SUPPRESS,
                   action=deprecated("--learning-rate", "--lr"))
    p.add_argument("--w-effort", type=float, default=0.0, help="weight of the effort term (CostWeights.effort)")
    p.add_argument("--w-chattering", type=float, default=0.01,
                   help="weight of the chattering term (CostWeights.chattering)")
    p.add_argument("--w-margin", type=float, default=1.0, help="weight of the margin term (CostWeights.margin)")
    p.add_argument("--tracking-term", default="ise", choices=("ise", "iae", "itae"),
                   help="tracking term of the cost over the steady window (CostWeights.tracking_term)")
    p.add_argument("--no-evaluate", action="store_true", help="skip the held-out / perturbed-plant table")
    p.add_argument("--out", required=True, help="FILE.json: the tuned gains (a --gains file) and the history")
    p.add_argument("--plot", default=None, help="PNG of the tuning history")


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


def _checked(args):
    """Everything checked before anything is compiled: output paths, numbers, gain names
    and their constraints, memory. Returns `(t1, plant, controller, reference, names,
    options, weights)`."""
    check_output_path(args.out, ".json", "--out")
    if args.plot:
        check_output_path(args.plot, ".png", "--plot")
    check_count(args.steps, "--steps")
    check_count(args.starts, "--starts")
    check_seed(args.seed)
    if not (math.isfinite(args.learning_rate) and args.learning_rate > 0):
        raise CLIError("--learning-rate (the Adam learning rate on log-gains) must be a finite number > 0; "
                       f"got {args.learning_rate!r}")
    weights_given = {"--w-effort": args.w_effort, "--w-chattering": args.w_chattering, "--w-margin": args.w_margin}
    for flag, v in weights_given.items():
        if not (math.isfinite(v) and v >= 0):
            raise CLIError(f"{flag} must be a finite number >= 0; got {v!r}")
    t1 = check_t1(args.t1)
    plant, controller, ref = setup(args)
    names = _checked_names(args, plant, controller)
    options = options_from(args, TUNE_OPTIONS)
    options.check(t1)
    # Forward and reverse pass keep about the metric grid of every start (and its cotangent).
    check_memory(t1, options, batch=2 * args.starts, fix="shorten --t1 or use fewer --starts")
    weights = CostWeights(tracking=1.0, effort=args.w_effort, chattering=args.w_chattering, margin=args.w_margin,
                          tracking_term=args.tracking_term)
    return t1, plant, controller, ref, names, options, weights


def _checked_names(args, plant, controller) -> list[str]:
    """The gains of `--params` (or the default ones), each a gain of the controller and
    inside its constraint (the library's `tuned_gains` check, named after the flag)."""
    names = (list(default_tune_params(controller)) if args.params is None
             else [n.strip() for n in args.params.split(",") if n.strip()])
    if not names:
        raise CLIError("--params names no gain to tune")
    if len(set(names)) != len(names):
        raise CLIError(f"--params names a gain twice: {names}")
    plant_names = [n for n in names if n in plant.parameter_names()]
    if plant_names:
        raise CLIError(f"--params: only controller gains can be tuned; {plant_names} are plant parameters")
    tunable = [n for n in controller.gain_names() if n != "iota"]
    unknown = [n for n in names if n not in tunable]
    if unknown:
        raise CLIError(f"unknown gain to tune {unknown} in --params for controller {controller.display_name()!r}; "
                       f"its gains: {tunable}")
    try:
        tuned_gains(plant, controller, names, what="gain to tune (--params)")
    except ValueError as e:
        raise CLIError(f"--params: {e}") from None
    return names


def run(args) -> int:
    t1, plant, controller, ref, names, options, weights = _checked(args)
    print(f"ehsjax tune: {args.controller!r} on preset {args.preset!r}, tuning {names}, t1 = {t1:g} s, "
          f"{args.steps} steps x {args.starts} start(s)")
    res = tune(plant, controller, names, ref, t1, steps=args.steps, starts=args.starts, seed=args.seed,
               learning_rate=args.learning_rate, weights=weights, options=options, log=print)
    if res.meta.get("stopped"):
        print(f"ehsjax tune: error: {res.meta['stopped']}; nothing written (rerun with a smaller --learning-rate)",
              file=sys.stderr)
        return 1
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
        from .._study_figures import fig_tune_history

        write_figure(args.plot, fig_tune_history(res))
        print(f"wrote {args.plot}")
    return 0
