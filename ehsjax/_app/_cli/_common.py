"""Options shared by the commands: plant, controller, gains, reference, solver, and how results are described;
the checks every command's request builder runs before anything is computed (inputs, memory, expected time),
and what every request embeds (`LoopInputs`, `CommonInputs`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from ..._batch._box import parameter_box
from ..._batch._checkpoint import check_folder
from ..._core._validate import check_integer
from ..._designs import (
    CONTROLLER_PLANT,
    CONTROLLERS,
    PLANT_MODELS,
    PLANT_PRESETS,
    RULE_CONTROLLERS,
    make_controller,
    make_plant,
)
from ..._loop._options import DEFAULT_OPTIONS, DEFAULT_SOLVER, Options, Solver, check_horizon
from ..._loop._state import check_loop
from ..._plant._base import plant_reference
from .._inputs import apply_gains, load_gains, load_plant_overrides, load_reference
from .._io import CLIError
from .._user import is_import_spec, user_controller, user_plant

__all__ = ["CLIError", "CommonInputs", "LoopInputs", "RunTime", "add_common", "add_solver", "add_yes", "build_plant",
           "check_count", "check_memory", "check_parameter_box", "check_reference_fits", "check_run_time",
           "check_seed", "check_t1", "checked_options", "common_request", "fmt", "how", "loop_inputs", "options_from",
           "parameter_names", "print_run_time", "solver_from", "state_size"]

# The most memory a command may plan to hold in saved arrays (metric grid, saved
# trajectory, the signals of one batched chunk) before it refuses to start.
MAX_SAVED_BYTES = 2 * 2**30

# Measured cost of a batched run on this project's CPU machine (2 shared cores, JAX 0.10.2,
# paper preset): `ehsjax.sweep` of one chunk of 8 configurations (+-10% around the default
# Kp / kappa1) at t1 = 2 s (the sweep default), timed on a second call (compiled).
# With the default solver of this tree (Dopri8, rtol = atol = 1e-9 on scaled states):
# PID 4.67 s wall = 0.29 s per configuration per simulated second (median 4.0e3 steps),
# compile 16 s; proposed-revised 6.66 s = 0.42 s per configuration per simulated second
# (1.9e4 steps), compile 14 s. (With the previous default, Tsit5 rtol 1e-9 / atol 1e-11:
# 0.25 and 1.98.) The BSC's cost is its violent first 10 ms (1.3e5 steps): 5.3 s per
# configuration (4 configurations, t1 = 0.2 s, 21.2 s wall), a fixed cost per configuration.
# Controllers not measured are costed as proposed-revised, the dearest measured rate.
# Entries: (fixed s per configuration, s per configuration per simulated second, compile s).
# Remeasure when the default solver changes.
RUN_COST = {"pid": (0.0, 0.29, 16.0), "proposed-revised": (0.0, 0.42, 14.0), "bsc": (5.3, 0.29, 14.0)}
# A batched run expected to take longer than this needs `--yes`.
MAX_RUN_S_WITHOUT_YES = 600.0


def _controller_help(default: str | None) -> str:
    names = ", ".join(f"{n} (diverges: every gain as printed)" if n == "proposed" else n for n in CONTROLLERS)
    fallback = (f"default {default}" if default else
                "default proposed-revised on the EHS models, rule-proposed on every other plant")
    return (f"one of: {names}; or package.module:attribute naming a controller or a factory f(plant) of one; "
            f"{fallback}")


def add_common(p, *, controllers=True, default_controller=None):
    if controllers:
        p.add_argument("--controller", default=default_controller, help=_controller_help(default_controller))
        p.add_argument("--bandwidth", type=float, default=None,
                       help="closed-loop bandwidth [rad/s] of the rule-* designs (default: the plant's "
                            "design_bandwidth(), 500 rad/s for the EHS)")
        p.add_argument("--observer-bandwidth", type=float, default=None,
                       help="observer bandwidth [rad/s] of the rule-* designs (default: 4 x --bandwidth)")
    p.add_argument("--plant-model", default=None,
                   help=f"one of {sorted(PLANT_MODELS)}, or package.module:attribute naming a plant or a factory "
                        "of one (default: the model the controller is designed for, else ehs)")
    p.add_argument("--preset", default=None,
                   help="preset of a built-in plant model (default paper): "
                        + "; ".join(f"{m}: {', '.join(sorted(PLANT_PRESETS[m]))}" for m in PLANT_MODELS))
    p.add_argument("--plant", default=None, help="JSON file of plant parameter overrides by name")
    p.add_argument("--gains", default=None, help="JSON file of gain name -> value")
    p.add_argument("--reference", default=None,
                   help="JSON file of a sum-of-sines reference (default: the plant's own, the paper's for the EHS)")


def add_solver(p):
    p.add_argument("--solver", default=None, help="solver method (default: the measured default)")
    p.add_argument("--rtol", type=float, default=None)
    p.add_argument("--atol", type=float, default=None)
    p.add_argument("--dt", type=float, default=None, help="fixed step [s] (with no rtol/atol)")


def solver_from(args) -> Solver:
    if args.solver is None and args.rtol is None and args.atol is None and args.dt is None:
        return DEFAULT_SOLVER
    method = args.solver or DEFAULT_SOLVER.method
    if args.rtol is None and args.atol is None and args.dt is not None:
        return Solver(method, dt=args.dt)
    rtol = args.rtol if args.rtol is not None else DEFAULT_SOLVER.rtol
    atol = args.atol if args.atol is not None else DEFAULT_SOLVER.atol
    return Solver(method, dt=args.dt or DEFAULT_SOLVER.dt, rtol=rtol, atol=atol, dtmax=DEFAULT_SOLVER.dtmax)


def options_from(args, base: Options = DEFAULT_OPTIONS) -> Options:
    """`base` with the solver named on the command line."""
    return Options(solver_from(args), base.bounds, base.metric_dt, base.steady_start, base.transient_end)


def add_yes(p):
    p.add_argument("--yes", action="store_true",
                   help=f"run even when the expected time is above {MAX_RUN_S_WITHOUT_YES / 60:g} minutes")


def build_plant(model: str, preset: str | None, plant_file: str | None):
    """The plant of `model` (a built-in name or `module:attribute`) and `preset`, with the
    overrides of `plant_file`; errors name the flag or the file."""
    overrides = load_plant_overrides(plant_file) if plant_file else {}
    if is_import_spec(model):
        if preset is not None:
            raise CLIError(f"--preset applies to the built-in plant models {sorted(PLANT_MODELS)}, not to "
                           f"--plant-model {model!r}")
        return user_plant(model, overrides)
    if model not in PLANT_MODELS:
        raise CLIError(f"unknown --plant-model {model!r}; known: {sorted(PLANT_MODELS)}, or "
                       "package.module:attribute for a plant of your own")
    preset = "paper" if preset is None else preset
    if preset not in PLANT_PRESETS[model]:
        raise CLIError(f"unknown --preset {preset!r} for plant model {model!r}; known presets: "
                       f"{sorted(PLANT_PRESETS[model])}")
    try:
        return make_plant(model, preset, **overrides)
    except ValueError as e:
        raise CLIError(f"plant file {plant_file!r}: {e}" if plant_file else str(e)) from None


def check_reference_fits(plant, reference, source: str | None = None):
    """The reference (None: the plant's own) inside the plant's output range and below its
    frequency limit; returns it."""
    try:
        return plant_reference(plant, reference)
    except ValueError as e:
        raise CLIError(f"reference file {source!r}: {e}" if source else str(e)) from None


def _controller_for(args, name, plant):
    bandwidths = {"bandwidth": vars(args).get("bandwidth"), "observer_bandwidth": vars(args).get("observer_bandwidth")}
    if is_import_spec(name):
        given = [f"--{k.replace('_', '-')}" for k, v in bandwidths.items() if v is not None]
        if given:
            raise CLIError(f"{', '.join(given)} apply to the rule-* designs, not to --controller {name!r}")
        return user_controller(name, plant)
    if name not in CONTROLLERS:
        raise CLIError(f"unknown --controller {name!r}; known: {list(CONTROLLERS)}, or package.module:attribute "
                       "for a controller of your own")
    if name not in RULE_CONTROLLERS:
        bandwidths = {k: v for k, v in bandwidths.items() if v is not None}
    elif bandwidths["bandwidth"] is None and plant.design_bandwidth() is None:
        raise CLIError(f"--controller {name} needs --bandwidth (rad/s): {type(plant).__name__} states no "
                       "design_bandwidth()")
    try:
        return make_controller(name, plant, **bandwidths)
    except ValueError as e:
        raise CLIError(str(e)) from None


@dataclass(frozen=True)
class LoopInputs:
    """The closed loop a command runs, resolved from the common options (nothing compiled):
    `plant`, `controller` (None for a command without `--controller`), `reference` (the
    checked one, or the plant's own), and the names its records give: `preset` (a user's
    plant by its `module:attribute`), `controller_name` (the resolved `--controller`),
    `plant_model` (`--plant-model` as given, None for the default)."""

    plant: Any
    controller: Any
    reference: Any
    preset: str
    controller_name: str | None
    plant_model: str | None


@dataclass(frozen=True)
class CommonInputs:
    """What every command that runs the loop shares: the `loop` (`LoopInputs`), the
    checked horizon `t1` and the `options` (the solver named on the command line)."""

    loop: LoopInputs
    t1: float
    options: Options

    @property
    def plant(self):
        return self.loop.plant

    @property
    def controller(self):
        return self.loop.controller

    @property
    def reference(self):
        return self.loop.reference

    @property
    def preset(self) -> str:
        return self.loop.preset

    @property
    def controller_name(self) -> str | None:
        return self.loop.controller_name


def _default_controller(model: str) -> str:
    if model == "ehs-valve":
        return "proposed-valve"
    return "proposed-revised" if model == "ehs" else "rule-proposed"


def loop_inputs(args) -> LoopInputs:
    """Plant, controller, reference from the common options (validated, nothing compiled),
    with the names records give them (`args` is left as parsed)."""
    takes_controller = "controller" in vars(args)
    name = vars(args).get("controller")
    model = args.plant_model or (CONTROLLER_PLANT.get(name) if name in CONTROLLER_PLANT else None) or "ehs"
    plant = build_plant(model, args.preset, args.plant)
    # records name a user's plant by its module:attribute
    preset = args.preset or ("paper" if model in PLANT_MODELS else model)
    if takes_controller and name is None:
        name = _default_controller(model)
    controller = _controller_for(args, name, plant) if name is not None else None
    gains = load_gains(args.gains) if args.gains else None
    if controller is not None and gains:
        controller = apply_gains(controller, gains, args.gains)
    ref = load_reference(args.reference) if args.reference else None
    ref = check_reference_fits(plant, ref, args.reference)
    if controller is not None:
        try:
            check_loop(plant, controller, ref)
        except ValueError as e:
            raise CLIError(str(e)) from None
    return LoopInputs(plant, controller, ref, preset, name, args.plant_model)


def checked_options(args, t1: float, base: Options = DEFAULT_OPTIONS) -> Options:
    """`base` with the solver named on the command line, checked against the horizon `t1`."""
    options = options_from(args, base)
    options.check(t1)
    return options


def common_request(args, t1: float, *, base: Options = DEFAULT_OPTIONS, loop: LoopInputs | None = None
                   ) -> CommonInputs:
    """The loop (`loop_inputs`, or `loop` where a command checks more in between) and the
    options for the checked horizon `t1`."""
    loop = loop_inputs(args) if loop is None else loop
    return CommonInputs(loop, t1, checked_options(args, t1, base))


# ---- numbers in range ------------------------------------------------------------------
def check_seed(seed, flag: str = "--seed") -> int:
    try:
        return check_integer(flag, seed, minimum=0)
    except ValueError as e:
        raise CLIError(f"{e} (a seed is a non-negative integer)") from None


def check_count(value, flag: str, minimum: int = 1) -> int:
    try:
        return check_integer(flag, value, minimum=minimum)
    except ValueError as e:
        raise CLIError(str(e)) from None


def check_t1(t1, flag: str = "--t1") -> float:
    try:
        return check_horizon(t1)
    except ValueError as e:
        raise CLIError(f"{flag}: {e}") from None


def parameter_names(text: str | None, flag: str = "--params") -> tuple[str, ...] | None:
    """The comma-separated plant parameters of `flag` (None: not given), none twice."""
    names = None if text is None else tuple(n.strip() for n in text.split(",") if n.strip())
    if names is not None and not names:
        raise CLIError(f"{flag} names no plant parameter")
    if names is not None and len(set(names)) != len(names):
        raise CLIError(f"{flag} names a parameter twice: {list(names)}")
    return names


def check_parameter_box(plant, names, spread: float, flag: str = "--params") -> None:
    """Every name a parameter of `plant`, both ends of its `+-spread` box a valid plant."""
    known = plant.parameter_names()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise CLIError(f"unknown plant parameter(s) {unknown} in {flag}; known: {sorted(known)}")
    try:
        box = parameter_box(plant, spread, names)
        for n, (lo, hi) in box.items():  # both ends of the box through the plant's checks
            plant.replace(**{n: lo})
            plant.replace(**{n: hi})
    except ValueError as e:
        raise CLIError(f"the +-{100 * spread:g}% box is not a valid plant: {e}") from None


def _size(n_bytes: float) -> str:
    for unit, k in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n_bytes >= k:
            return f"{n_bytes / k:.3g} {unit}"
    return f"{n_bytes / 1024:.3g} KiB"


def state_size(plant, controller, reference) -> int:
    """Numbers in the closed loop's state (plant + controller), without compiling."""
    cs = controller.init(plant, reference)
    return int(np.size(plant.initial_state())) + sum(int(np.size(a)) for a in jax.tree_util.tree_leaves(cs))


def check_memory(t1: float, options: Options, *, save_dt: float | None = None, n_state: int = 0, batch: int = 1,
                 what: str = "--t1", fix: str = "shorten --t1"):
    """Refuse, before any array is allocated, a run whose saved arrays would exceed
    `MAX_SAVED_BYTES`: the metric grid (`t1/metric_dt` samples of `(t, e, u)`, kept on
    the device and copied to the host: 48 bytes each, per member of a batch of
    `batch`) and, for a saved trajectory, `t1/save_dt` rows of the state, the
    diagnostics and the true model terms (about `3 n_state + 16` numbers of 8 bytes)."""
    n_metric = t1 / options.metric_dt + 1
    need = n_metric * 48 * batch
    parts = [f"{n_metric:.3g} metric samples (every {options.metric_dt:g} s)" + (f" x {batch}" if batch > 1 else "")]
    if save_dt is not None:
        n_save = t1 / save_dt + 1
        need += n_save * 8 * (3 * n_state + 16)
        parts.append(f"{n_save:.3g} trajectory rows (every {save_dt:g} s)")
    if need > MAX_SAVED_BYTES:
        most = t1 * MAX_SAVED_BYTES / need
        raise CLIError(
            f"{what} {t1:g} s would need about {_size(need)} of saved arrays ({', '.join(parts)}); the limit is "
            f"{_size(MAX_SAVED_BYTES)}: {fix}" + (f" (at most about {most:.3g} s here)" if "t1" in fix else "")
        )
    return need


def expected_run_time(controller_name: str, n_configs: int, t1: float) -> tuple[float, str]:
    """`(seconds, how)`: the expected wall time of `n_configs` runs of horizon `t1`
    (from `RUN_COST`, measured on 2 CPU cores)."""
    key = controller_name if controller_name in RUN_COST else "proposed-revised"
    fixed, rate, compile_s = RUN_COST[key]
    secs = n_configs * (fixed + t1 * rate) + compile_s
    per = f"{rate:g} s per configuration per simulated second" + (f" + {fixed:g} s per configuration" if fixed else "")
    how = (f"{n_configs} configurations x {t1:g} s x {per} (measured for {key} on 2 CPU cores) + about "
           f"{compile_s:g} s compile")
    return secs, how


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 2 * 3600:
        return f"{s / 60:.0f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


@dataclass(frozen=True)
class RunTime:
    """The expected wall time of a batched run: `seconds` and `how` it was estimated."""

    seconds: float
    how: str


def check_run_time(yes: bool, controller_name: str, n_configs: int, t1: float) -> RunTime:
    """The expected time of a batched run; refuses one expected to take longer than
    `MAX_RUN_S_WITHOUT_YES` unless `yes` (`--yes`)."""
    secs, how_ = expected_run_time(controller_name, n_configs, t1)
    if secs > MAX_RUN_S_WITHOUT_YES and not yes:
        raise CLIError(
            f"this run is expected to take about {_duration(secs)} ({how_}), above the "
            f"{MAX_RUN_S_WITHOUT_YES / 60:g}-minute limit of a run without --yes: pass --yes to run it anyway, "
            "or use fewer configurations or a shorter --t1"
        )
    return RunTime(secs, how_)


def print_run_time(command: str, run_time: RunTime) -> None:
    """The expected time, printed before a batched run starts."""
    print(f"ehsjax {command}: expected time about {_duration(run_time.seconds)} ({run_time.how}; an accelerator "
          "is usually faster)")


def fmt(v):
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def how(meta) -> str:
    """One line: how the numbers of a result were obtained."""
    s = meta["solver"]
    if "rtol" in s:
        sol = f"{s['method']} adaptive (rtol={s['rtol']:g}, atol={s['atol']:g}"
        sol += ", scaled states)" if str(s.get("states", "")).startswith("scaled") else ")"
    else:
        sol = f"{s['method']} fixed dt={s['dt']:g} s"
    return (
        f"solver {sol}; horizon t1={meta['t1']:g} s; metrics on a {meta['metric_dt']:g} s grid; "
        f"steady window [{meta['steady_window'][0]:g}, {meta['steady_window'][1]:g}] s; "
        f"transient window [0, {meta['transient_window'][1]:g}] s"
    )


def add_resume(p):
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run of the same --out from its finished chunks (kept in OUT.chunks/)")


def checkpoint_for(out: str, resume: bool) -> Path:
    """The folder of finished chunks of `--out` (`OUT.chunks`), checked before computing."""
    folder = Path(str(out) + ".chunks")
    check_folder(folder)  # a folder that cannot be created is refused before computing
    if folder.exists() and not folder.is_dir():
        raise CLIError(f"{str(folder)!r} exists and is not a folder; remove it")
    if folder.exists() and not resume:
        raise CLIError(f"an interrupted run of {str(out)!r} left its finished chunks in {str(folder)!r}; "
                       "continue it with --resume, or remove that folder to start again")
    return folder


def start_checkpoint(folder: Path, resume: bool) -> None:
    """Say how many finished chunks a resumed run starts from."""
    if resume and folder.exists():
        n = len(list(folder.glob("chunk_*.npz")))
        print(f"resuming from {n} finished chunk(s) in {folder}/")


def finish_checkpoint(folder: Path) -> None:
    """The final file is written: the chunks are no longer needed."""
    import shutil

    shutil.rmtree(folder, ignore_errors=True)
