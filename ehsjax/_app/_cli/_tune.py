"""`ehsjax tune`: gradient-based gain tuning through the simulated closed loop."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import diffrax
import numpy as np

from ..._batch._generalise import evaluate_generalisation
from ..._batch._tune import DEFAULT_PARAMS, TUNE_OPTIONS, CostWeights, default_tune_params, tune
from ..._batch._adjoint import ExponentialAdjoint, describe_adjoint
from ..._batch._tuning_setup import tuned_gains
from ..._certificate import certify
from ..._loop._options import Options
from ..._plant import EHS
from .._io import check_output_path, write_figure, write_json
from .._tables import format_evaluation
from ._common import (
    CLIError,
    CommonInputs,
    add_common,
    add_solver,
    check_count,
    check_memory,
    check_parameter_box,
    check_seed,
    check_t1,
    common_request,
    loop_inputs,
    options_from,
    parameter_names,
)
from ._grammar import deprecated

HELP = "gradient-based gain tuning through the rollout, against (72)"

# The relative half-width of the generalisation check's perturbed plants (evaluate_generalisation's default).
GENERALISATION_SPREAD = 0.2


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
    p.add_argument("--gradient", default="adjoint", choices=("adjoint", "reverse"),
                   help="adjoint (default): the loop's continuous adjoint (ehsjax.ExponentialAdjoint, approximate; "
                        "about 3-7x a forward run, at most about as much as reverse mode, quicker to compile); "
                        "reverse: reverse mode through the solver's steps (exact for the computed rollout, about 5x a "
                        "forward run)")
    p.add_argument("--adjoint-dt", type=float, default=None,
                   help="longest step of --gradient adjoint [s] (default 2.5e-4)")
    p.add_argument("--no-evaluate", action="store_true", help="skip the held-out / perturbed-plant table")
    p.add_argument("--perturb", default=None,
                   help="comma-separated plant parameters the held-out / perturbed-plant table sets to 1 -+ 0.2 "
                        "times their value, one at a time (default: the plant's uncertain_parameters(), for the EHS "
                        f"{','.join(EHS().uncertain_parameters())})")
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


@dataclass(frozen=True)
class TuneRequest:
    """Every checked input of `ehsjax tune`: the loop, horizon and tuning options
    (`common`), the gains to tune (`names`), Adam's `steps`, `starts`, `seed` and
    `learning_rate`, the cost `weights`, the generalisation check (`evaluate`, the plant
    parameters it `perturbs` or None for the plant's own list, its `evaluate_options`),
    the files (`out`, `plot`), `quiet`."""

    common: CommonInputs
    names: tuple[str, ...]
    steps: int
    starts: int
    seed: int
    learning_rate: float
    weights: CostWeights
    evaluate: bool
    perturbed: tuple[str, ...] | None
    adjoint: ExponentialAdjoint | diffrax.RecursiveCheckpointAdjoint
    evaluate_options: Options
    out: str
    plot: str | None
    quiet: bool


def _checked_numbers(args) -> None:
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


def _perturbed(text, evaluate: bool, plant) -> tuple[str, ...] | None:
    """The plant parameters of `--perturb` (None: the plant's own list), checked like
    montecarlo's `--params` (at the generalisation check's +-20%)."""
    if text is None:
        return None
    if not evaluate:
        raise CLIError("--perturb sets the generalisation check, which --no-evaluate skips: drop one of them")
    names = parameter_names(text, "--perturb")
    check_parameter_box(plant, names, GENERALISATION_SPREAD, "--perturb")
    return names


def tune_request(args) -> TuneRequest:
    """The one reader of `args`: everything checked before anything is compiled (output
    paths, numbers, gain names and their constraints, memory, the perturbed parameters)."""
    check_output_path(args.out, ".json", "--out")
    if args.plot:
        check_output_path(args.plot, ".png", "--plot")
    _checked_numbers(args)
    t1 = check_t1(args.t1)
    loop = loop_inputs(args)
    names = _checked_names(args.params, loop.plant, loop.controller)
    common = common_request(args, t1, base=TUNE_OPTIONS, loop=loop)
    # Forward and reverse pass keep about the metric grid of every start (and its cotangent).
    check_memory(t1, common.options, batch=2 * args.starts, fix="shorten --t1 or use fewer --starts")
    weights = CostWeights(tracking=1.0, effort=args.w_effort, chattering=args.w_chattering, margin=args.w_margin,
                          tracking_term=args.tracking_term)
    evaluate = not args.no_evaluate
    perturbed = _perturbed(args.perturb, evaluate, loop.plant)
    return TuneRequest(common, tuple(names), args.steps, args.starts, args.seed, args.learning_rate, weights,
                       evaluate, perturbed, _adjoint(args), options_from(args), args.out, args.plot, bool(args.quiet))


def _adjoint(args) -> ExponentialAdjoint | diffrax.RecursiveCheckpointAdjoint:
    """The gradient of `--gradient` / `--adjoint-dt`."""
    if args.gradient == "reverse":
        if args.adjoint_dt is not None:
            raise CLIError("--adjoint-dt sets the step of --gradient adjoint (the default); drop it or drop "
                           "--gradient reverse")
        return diffrax.RecursiveCheckpointAdjoint()
    try:
        return ExponentialAdjoint() if args.adjoint_dt is None else ExponentialAdjoint(args.adjoint_dt)
    except ValueError:
        raise CLIError(f"--adjoint-dt must be a finite number > 0 [s]; got {args.adjoint_dt!r}") from None


def _checked_names(params, plant, controller) -> list[str]:
    """The gains of `--params` (or the default ones), each a gain of the controller and
    inside its constraint (the library's `tuned_gains` check, named after the flag)."""
    names = (list(default_tune_params(controller)) if params is None
             else [n.strip() for n in params.split(",") if n.strip()])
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
    return _execute(tune_request(args))


def _execute(req: TuneRequest) -> int:
    """Run the checked request: the tuning, the certificate lines, the generalisation
    table, the gains file and the figure."""
    c = req.common
    names = list(req.names)
    print(f"ehsjax tune: {c.controller_name!r} on preset {c.preset!r}, tuning {names}, t1 = {c.t1:g} s, "
          f"{req.steps} steps x {req.starts} start(s); gradient: {describe_adjoint(req.adjoint)}")
    res = tune(c.plant, c.controller, names, c.reference, c.t1, steps=req.steps, starts=req.starts, seed=req.seed,
               learning_rate=req.learning_rate, weights=req.weights, options=c.options, log=print, adjoint=req.adjoint)
    if res.meta.get("stopped"):
        print(f"ehsjax tune: error: {res.meta['stopped']}; nothing written (rerun with a smaller --learning-rate)",
              file=sys.stderr)
        return 1
    tuned = c.controller.with_gains(res.best_gains)
    print()
    print("tuned gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in res.best_gains.items()))
    cert = _certificate_lines(c.controller, tuned, c.plant) if c.controller.observer_design() is not None else None
    ev = None
    if req.evaluate:
        print("\ngeneralisation (steady RMS error):")
        ev = evaluate_generalisation(c.plant, c.controller, tuned, c.t1, spread=GENERALISATION_SPREAD,
                                     options=req.evaluate_options, perturbed=req.perturbed)
        print(format_evaluation(ev))
    doc = {
        "controller": c.controller_name,
        "preset": c.preset,
        "gains": res.best_gains,
        "initial_gains": {n: float(v) for n, v in zip(res.names, res.initial[0], strict=True)},
        "certificate": cert,
        "meta": res.meta,
        "history": {k: np.asarray(v).tolist() for k, v in res.history.items()},
        "evaluation": ev,
        "usage": f"ehsjax simulate --controller {c.controller_name} --gains {req.out} --out run.npz",
    }
    write_json(req.out, doc)
    print(f"wrote {req.out} (a gains file: {doc['usage']})")
    if req.plot:
        from .._study_figures import fig_tune_history

        write_figure(req.plot, fig_tune_history(res))
        print(f"wrote {req.plot}")
    return 0
