"""`ehsjax certify`: the conditions (72) and Lemma 3's bounds for an NDSO design, or
(with `--scenario`) a scenario certificate of a closed-loop spec over a box of plants."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from ..._batch._falsify import falsify
from ..._batch._scenario import check_scenario_inputs, scenario_certificate
from ..._batch._spec import Spec
from ..._certificate import certify
from ..._core._validate import check_real
from ..._loop._options import check_horizon
from ..._plant import EHS
from .._certificate_table import format_certificate
from .._inputs import load_json_object
from .._io import check_output_path, write_figure, write_json
from .._progress import progress_bar
from ._common import (
    CLIError,
    CommonInputs,
    LoopInputs,
    add_common,
    add_solver,
    check_count,
    common_request,
    how,
    loop_inputs,
)
from ._grammar import deprecated

HELP = ("stability conditions (72), Gamma1, Gamma2, C (69), Tc (70), bound (71); "
        "--scenario: a probabilistic certificate of a spec over a box of plants")

# Default spec of `--scenario` (EHS units), from the nominal proposed-revised run on the
# paper preset at t1 = 2 s (steady window [1, 2] s; the same to 4 digits with Tsit5 at
# rtol 1e-9 / atol 1e-11 and with the scaled Dopri8 at rtol = atol = 1e-9):
# steady max |e| = 4.604e-7 m, peak |u| = 101.83 V (at t = 0, for every plant of the box).
# e_max = 5e-6 m is about 10x that error (room for a +-20% plant while still far below
# the PID's 5e-4 m); u_max = 200 V is about 2x the peak input (the paper gives no valve
# input range). Measured over the +-20% box (N = 688): max |e| <= 4.78e-7 m.
DEFAULT_E_MAX = 5e-6
DEFAULT_U_MAX = 200.0
SCENARIO_DEFAULTS = {"epsilon": 0.01, "beta": 1e-3, "spread": 0.2, "params": None,
                     "seed": 0, "t1": 2.0, "chunk_size": 64, "falsify_starts": 4, "falsify_steps": 10}
# Options of the (72) report that a scenario run does not use, and the other way round.
_ONLY_72 = {"bounds": "--bounds", "lambda0": "--lambda0"}
_ONLY_SCENARIO = {"epsilon": "--epsilon", "beta": "--beta", "spread": "--spread", "params": "--params",
                  "seed": "--seed", "t1": "--t1", "samples": "--samples", "e_max": "--e-max", "u_max": "--u-max",
                  "rms_max": "--rms-max", "plot": "--plot", "chunk_size": "--chunk-size",
                  "falsify_starts": "--falsify-starts", "falsify_steps": "--falsify-steps", "solver": "--solver",
                  "rtol": "--rtol", "atol": "--atol", "dt": "--dt", "falsify_target": "--falsify-target"}


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--bounds", default=None, help="(72) only: JSON of the bounds the paper leaves unknown (see docs)")
    p.add_argument("--lambda0", type=float, default=None, help="(72) only: lambda0 of Lemma 3, in (0, 1) (default 0.5)")
    p.add_argument("--out", dest="json", default=None, help="FILE.json: the certificate as (strict) JSON")
    p.add_argument("--json", dest="json", help=argparse.SUPPRESS, action=deprecated("--out", "--json"))
    g = p.add_argument_group("scenario certificate (--scenario)")
    g.add_argument("--scenario", action="store_true",
                   help="certify a closed-loop spec over a box of plants by i.i.d. sampling (any controller)")
    g.add_argument("--epsilon", type=float, default=None, help="violation probability, in (0, 1) (default 0.01)")
    g.add_argument("--beta", type=float, default=None, help="1 - confidence, in (0, 1) (default 1e-3)")
    g.add_argument("--spread", type=float, default=None, help="relative half-width of the box (default 0.2 = +-20%%)")
    g.add_argument("--params", default=None,
                   help="comma-separated plant parameters to draw (default: the plant's uncertain_parameters(), "
                        f"for the EHS {','.join(EHS().uncertain_parameters())})")
    g.add_argument("--seed", type=int, default=None, help="seed of the draws (default 0)")
    g.add_argument("--samples", type=int, default=None,
                   help="N (default: the smallest N for which 0 violations give (epsilon, beta))")
    g.add_argument("--e-max", type=float, default=None,
                   help=f"bound on the steady max |e| [m] (default {DEFAULT_E_MAX:g})")
    g.add_argument("--u-max", type=float, default=None, help=f"bound on max |u| [V] (default {DEFAULT_U_MAX:g})")
    g.add_argument("--rms-max", type=float, default=None, help="bound on the steady RMS error [m] (default: none)")
    g.add_argument("--t1", type=float, default=None, help="horizon [s] (default 2; steady window [t1/2, t1])")
    g.add_argument("--chunk-size", type=int, default=None, help="configurations per batched call (default 64)")
    g.add_argument("--falsify", action="store_true", help="then search the box for a worse plant by gradient")
    g.add_argument("--falsify-starts", type=int, default=None, help="starts of the falsifier (default 4)")
    g.add_argument("--falsify-steps", type=int, default=None, help="iterations of the falsifier (default 10)")
    g.add_argument("--falsify-target", default=None,
                   help="margin the falsifier drives down: one of stable, max_abs_error_steady, max_abs_u, "
                        "rms_error_steady (default: the smallest of them)")
    g.add_argument("--plot", default=None,
                   help="PNG of the margin distribution (with --falsify also PLOT-falsification.png)")


def _given(args, names):
    return [flag for key, flag in names.items() if getattr(args, key, None) is not None]


@dataclass(frozen=True)
class CertifyRequest:
    """Every checked input of `ehsjax certify` without `--scenario`: the `loop` (an NDSO
    design), `lambda0` of Lemma 3, the `bounds` the paper leaves unknown (or None), the
    output file `json` (or None)."""

    loop: LoopInputs
    lambda0: float
    bounds: dict | None
    json: str | None


@dataclass(frozen=True)
class ScenarioRequest:
    """Every checked input of `ehsjax certify --scenario`: the loop, horizon and options
    (`common`), the `spec`, the certificate's `epsilon`, `beta`, `n_samples`, `seed` and
    box (`spread` around the plant parameters `params`; None: the plant's
    `uncertain_parameters()`), `chunk_size`, the falsifier (`falsify`, `falsify_starts`,
    `falsify_steps`, `falsify_target`), the files (`json`, `plot`, and with `--falsify`
    the falsification figure `falsification_plot`)."""

    common: CommonInputs
    spec: Spec
    epsilon: float
    beta: float
    n_samples: int
    seed: int
    spread: float
    params: tuple[str, ...] | None
    chunk_size: int
    falsify: bool
    falsify_starts: int
    falsify_steps: int
    falsify_target: str | None
    json: str | None
    plot: str | None
    falsification_plot: str | None

    @property
    def drawn(self) -> tuple[str, ...]:
        """The plant parameters the box spans (`params`, or the plant's own list)."""
        return tuple(self.common.plant.uncertain_parameters()) if self.params is None else self.params


def certify_request(args) -> CertifyRequest | ScenarioRequest:
    """The one reader of `args`: the (72) request, or with `--scenario` the scenario
    request; every input and output path checked before anything is computed."""
    if args.scenario:
        return _scenario_request(args)
    if args.falsify:
        raise CLIError("--falsify needs --scenario")
    extra = _given(args, _ONLY_SCENARIO)
    if extra:
        raise CLIError(f"{', '.join(extra)}: scenario option(s), not used without --scenario")
    lambda0 = 0.5 if args.lambda0 is None else args.lambda0
    check_real("--lambda0", lambda0, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    if args.json:
        check_output_path(args.json, ".json", "--out")
    loop = loop_inputs(args)
    if loop.controller.observer_design() is None:
        raise CLIError(f"the certificate (72) is for the proposed controller (one with an NDSO design); got "
                       f"--controller {loop.controller_name!r}")
    bounds = load_json_object(args.bounds, "bounds") if args.bounds else None
    return CertifyRequest(loop, lambda0, bounds, args.json)


def run(args) -> int:
    req = certify_request(args)
    return _execute_scenario(req) if isinstance(req, ScenarioRequest) else _execute(req)


def _execute(req: CertifyRequest) -> int:
    """The (72) report of the checked request, and its JSON record."""
    loop = req.loop
    cert = certify(loop.controller, loop.plant, bounds=req.bounds, lambda0=req.lambda0)
    print(f"Stability certificate (72) for {loop.controller.display_name()!r} on preset {loop.preset!r}")
    print(format_certificate(cert))
    if req.json:
        d = cert.to_dict()
        d.update(preset=loop.preset, controller=loop.controller_name, gains=loop.controller.gains())
        write_json(req.json, d)
        print(f"wrote {req.json}")
    return 0


def _falsification_plot_path(plot: str) -> str:
    p = Path(plot)
    return str(p.with_name(p.stem + "-falsification.png"))


def _execute_scenario(req: ScenarioRequest) -> int:
    """The scenario certificate of the checked request, its record, figure and falsification."""
    c, spec = req.common, req.spec
    plant = c.plant
    print(f"ehsjax certify --scenario: {c.controller.display_name()!r} on preset {c.preset!r}; N = {req.n_samples} "
          f"plants uniform in +-{100 * req.spread:g}% of {list(req.drawn)}, seed {req.seed}; spec: stable, steady "
          f"max |e| <= {spec.e_max:g} {plant.output_unit()}, max |u| <= {spec.u_max:g} {plant.input_unit()}"
          + (f", rms <= {spec.rms_max:g} {plant.output_unit()}" if spec.rms_max else ""))
    cert = scenario_certificate(plant, c.controller, spec, n_samples=req.n_samples, epsilon=req.epsilon,
                                beta=req.beta, spread=req.spread, params=req.params, seed=req.seed,
                                reference=c.reference, t1=c.t1, options=c.options, chunk_size=req.chunk_size,
                                progress=progress_bar("certify"))
    _print_scenario(cert)
    doc = None
    if req.json:
        # Written now, and again with the falsification: a long search never costs the certificate.
        doc = _scenario_doc(req, cert)
        write_json(req.json, doc)
        print(f"wrote {req.json}")
    if req.plot:
        from .._study_figures import fig_scenario

        write_figure(req.plot, fig_scenario(cert))
        print(f"wrote {req.plot}")
    if req.falsify:
        fals = falsify(plant, c.controller, spec, init=cert, target=req.falsify_target, starts=req.falsify_starts,
                       steps=req.falsify_steps, seed=req.seed, reference=c.reference, t1=c.t1, options=c.options,
                       chunk_size=req.chunk_size, log=print)
        _report_falsification(req, fals, doc)
    return 0


def _scenario_settings(args):
    """`(settings with defaults, spec, t1, names or None)`; refuses options of the (72)
    report, falsifier options without `--falsify`, and bad output paths, numbers and names."""
    extra = _given(args, _ONLY_72)
    if extra:
        raise CLIError(f"{', '.join(extra)}: option(s) of the (72) certificate, not used with --scenario")
    if not args.falsify and any(v is not None for v in (args.falsify_starts, args.falsify_steps, args.falsify_target)):
        raise CLIError("--falsify-starts, --falsify-steps and --falsify-target need --falsify")
    a = {k: (getattr(args, k) if getattr(args, k) is not None else v) for k, v in SCENARIO_DEFAULTS.items()}
    if args.json:
        check_output_path(args.json, ".json", "--out")
    if args.plot:
        check_output_path(args.plot, ".png", "--plot")
        if args.falsify:
            check_output_path(_falsification_plot_path(args.plot), ".png", "--plot (falsification figure)")
    spec = Spec(DEFAULT_E_MAX if args.e_max is None else args.e_max,
                DEFAULT_U_MAX if args.u_max is None else args.u_max, args.rms_max)
    if args.falsify_target is not None and args.falsify_target not in spec.names:
        raise CLIError(f"--falsify-target must be one of {list(spec.names)}; got {args.falsify_target!r}")
    t1 = check_horizon(a["t1"])
    names = None if a["params"] is None else tuple(n.strip() for n in a["params"].split(",") if n.strip())
    if names is not None and not names:
        raise CLIError("--params names no plant parameter")
    check_count(a["chunk_size"], "--chunk-size")
    check_count(a["falsify_starts"], "--falsify-starts")
    check_count(a["falsify_steps"], "--falsify-steps", minimum=0)
    return a, spec, t1, names


def _scenario_request(args) -> ScenarioRequest:
    """The checked scenario request (`_scenario_settings`, then the loop, the options and
    the certificate's own checks: epsilon, beta, box, parameter names, seed, N)."""
    a, spec, t1, names = _scenario_settings(args)
    common = common_request(args, t1)
    _, _, n, _, _ = check_scenario_inputs(common.plant, common.controller, spec, a["epsilon"], a["beta"],
                                          args.samples, a["seed"], names, a["spread"], None)
    if args.falsify and a["falsify_starts"] > n:
        raise CLIError(f"--falsify-starts {a['falsify_starts']} exceeds the {n} samples it starts from")
    return ScenarioRequest(common, spec, a["epsilon"], a["beta"], n, a["seed"], a["spread"], names, a["chunk_size"],
                           bool(args.falsify), a["falsify_starts"], a["falsify_steps"], args.falsify_target,
                           args.json, args.plot,
                           _falsification_plot_path(args.plot) if args.plot and args.falsify else None)


def _print_scenario(cert) -> None:
    meta = cert.meta
    print(cert.statement)
    print(f"violations k = {cert.n_violations} of N = {cert.n_samples}; eps_k = {cert.epsilon_bound:.4g} at "
          f"beta = {cert.beta:g}; N needed for (epsilon, beta) with 0 violations: {cert.n_required}")
    w = cert.worst
    print(f"worst sample #{w['index']}: smallest margin {w['smallest_margin']:.4g} (result {w['result']}); "
          + ", ".join(f"{k} = {v:.4g}" for k, v in w["params"].items()))
    print("  margins: " + ", ".join(f"{k} {v:.4g}" for k, v in w["margins"].items()))
    nm = cert.nominal
    print(f"nominal plant: smallest margin {nm['smallest_margin']:.4g} (result {nm['result']})")
    print(f"({how(meta)}; {meta['wall_time_s']:.1f} s wall for {meta['n_configs']} runs incl. compile)")


def _scenario_doc(req: ScenarioRequest, cert) -> dict:
    """The certificate's record with what the command line chose (preset, controller, gains)."""
    loop = req.common.loop
    doc = cert.to_dict()
    doc["how"].update(preset=loop.preset, controller_preset=loop.controller_name,
                      plant_model=loop.plant_model or "default for the controller")
    doc.update(preset=loop.preset, controller=loop.controller_name, gains=loop.controller.gains(),
               box_spread=req.spread)
    return doc


def _report_falsification(req: ScenarioRequest, fals, doc) -> None:
    """Print the falsifier's outcome; write its figure and the record with it, where asked."""
    c = fals.comparison
    fw = fals.worst
    print(f"falsification: worst {c['target']} {fw['target_margin']:.4g} (simulate, result {fw['result']}) "
          f"from {c['start_worst_margin']:.4g} at the starts, in {c['gradient_rollouts']} rollouts + gradients, "
          f"{c['gradient_wall_s_including_compile']:.0f} s; random: {c['random_worst_margin']:.4g} "
          f"in {c['random_rollouts']} rollouts, {c['random_wall_s_including_compile']:.0f} s")
    print("  worst found: " + ", ".join(f"{k} = {v:.4g}" for k, v in fw["params"].items()))
    if req.falsification_plot:
        from .._study_figures import fig_falsification

        write_figure(req.falsification_plot, fig_falsification(fals))
        print(f"wrote {req.falsification_plot}")
    if doc is not None:
        doc["falsification"] = fals.to_dict()
        write_json(req.json, doc)
        print(f"wrote {req.json} (with the falsification)")
