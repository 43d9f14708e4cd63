"""`ehsjax reproduce`: Section 5 of the paper, metrics and figures."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..._core._reference import paper_reference
from ..._designs import make_controller
from ..._loop._options import Options
from .._inputs import load_gains, load_plant_overrides, load_reference
from .._io import check_output_folder
from .._reproduce import DEFAULT_T1, REPRODUCE_CONTROLLERS, SAVE_DT, prepare_reproduce, run_reproduce
from .._tables import format_reproduce
from ._common import (
    CLIError,
    add_common,
    add_solver,
    build_plant,
    check_memory,
    check_reference_fits,
    check_t1,
    checked_options,
    state_size,
)

HELP = "Section 5: PID, BSC and the proposed controller, metrics and figures"


def add_arguments(p):
    add_common(p, controllers=False)
    add_solver(p)
    p.add_argument("--out", default="reproduce_out", help="output FOLDER (metrics.json and the figures)")
    p.add_argument("--t1", type=float, default=DEFAULT_T1, help=f"horizon [s] (default {DEFAULT_T1:g})")
    p.add_argument("--no-figures", action="store_true", help="metrics only")
    p.add_argument("--runs-at-once", type=int, default=None,
                   help="how many controllers' runs overlap (default: one per device, on a CPU one per core; "
                        "1: one at a time)")


@dataclass(frozen=True)
class ReproduceRequest:
    """Every checked input of `ehsjax reproduce`: the output folder `out`, the resolved
    `preset`, the horizon `t1`, the `gains` (a gains file's contents, from
    `gains_source`), the plant `overrides`, the `reference` (None: the paper's), the
    `options`, `figures`, `quiet`, `runs_at_once` (None: one per core)."""

    out: str
    preset: str
    t1: float
    gains: dict | None
    gains_source: str | None
    overrides: dict | None
    reference: Any
    options: Options
    figures: bool
    quiet: bool
    runs_at_once: int | None = None


def reproduce_request(args) -> ReproduceRequest:
    """The one reader of `args`: everything checked before anything is compiled and before
    `--out` is created (the folder, the horizon, every input file, the controllers with
    the gains, memory)."""
    if getattr(args, "plant_model", None) is not None:
        raise CLIError(f"--plant-model does not apply to reproduce (Section 5 is run on the paper's EHS model); "
                       f"got --plant-model {args.plant_model!r}")
    check_output_folder(args.out, "--out")
    at_once = getattr(args, "runs_at_once", None)
    if at_once is not None and at_once < 1:
        raise CLIError(f"--runs-at-once must be an integer >= 1; got {at_once}")
    t1 = check_t1(args.t1)
    preset = "paper" if args.preset is None else args.preset
    gains = load_gains(args.gains) if args.gains else None
    plant = build_plant("ehs", preset, args.plant)
    overrides = load_plant_overrides(args.plant) if args.plant else None
    ref = load_reference(args.reference) if args.reference else None
    check_reference_fits(plant, ref if ref is not None else paper_reference(), args.reference)
    options = checked_options(args, t1)
    check_memory(t1, options, save_dt=SAVE_DT, n_state=state_size(plant, make_controller("proposed-revised", plant),
                                                                  paper_reference()),
                 batch=len(REPRODUCE_CONTROLLERS))
    prepare_reproduce(args.out, preset, t1, gains, overrides, ref, options, gains_source=args.gains)
    return ReproduceRequest(args.out, preset, t1, gains, args.gains, overrides, ref, options,
                            not args.no_figures, bool(args.quiet), at_once)


def run(args) -> int:
    return _execute(reproduce_request(args))


def _execute(req: ReproduceRequest) -> int:
    """Run the checked request: Section 5's runs, metrics.json and the figures."""
    print(f"ehsjax reproduce: preset {req.preset!r}, t1 = {req.t1:g} s, writing to {req.out}/")
    metrics = run_reproduce(req.out, req.preset, req.t1, req.gains, req.overrides, req.reference, req.options,
                            figures=req.figures, gains_source=req.gains_source, concurrency=req.runs_at_once,
                            log=(lambda *a, **k: None) if req.quiet else print)
    print()
    print(format_reproduce(metrics))
    print(f"\nwrote {req.out}/metrics.json" + ("" if not req.figures else " and figures fig2-fig9 (PNG)"))
    return 0
