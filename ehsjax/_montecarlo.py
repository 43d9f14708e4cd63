"""Monte Carlo robustness: plant parameters drawn uniformly around a preset, one batched sweep.

Each of `MC_PARAMETERS` (mass, bulk modulus, leakage, friction, load, dead
volumes) is drawn independently and uniformly in `[v (1 - spread), v (1 + spread)]`
around the plant's value `v` (numpy `default_rng(seed)`, through
`ehsjax._sweep.random_samples`), and every sample is run by `ehsjax.sweep` (one
compiled, vmapped call per chunk). The controller is the same for all samples:
it keeps the gains and the "known" model values it was built with (for the
proposed controller, `known_g` is evaluated on the sampled plant: `g2 = 1/m` and the
nominal `g3` follow the sample, as they would if the controller were designed for
that plant's data sheet; the BSC uses the sampled plant's exact model).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from ._closed_loop import DEFAULT_SOLVER, Bounds, check_horizon
from ._sweep import SweepResult, random_samples, sweep

MC_PARAMETERS = ("m", "beta", "Ct", "b1", "b2", "Fext", "V10", "V20")
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)
TABLE_METRICS = ("max_abs_error_steady", "rms_error_steady")


@dataclasses.dataclass
class MonteCarloResult:
    sweep: SweepResult
    table: dict
    spread: float
    seed: int

    @property
    def n(self) -> int:
        return self.sweep.n

    def save(self, path: str):
        self.sweep.meta["montecarlo"] = {"spread": self.spread, "seed": self.seed, "table": self.table}
        self.sweep.save(path)


def check_montecarlo(samples, spread) -> tuple[int, float]:
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples <= 0:
        raise ValueError(f"samples must be a positive integer; got samples={samples!r}")
    if isinstance(spread, bool) or not isinstance(spread, int | float | np.floating):
        raise ValueError(f"spread must be a number in (0, 1); got spread={spread!r}")
    spread = float(spread)
    if not (math.isfinite(spread) and 0.0 < spread < 1.0):
        raise ValueError(f"spread must be in (0, 1) (a relative half-width: 0.2 = +-20%); got spread={spread!r}")
    return int(samples), spread


def parameter_box(plant, spread: float, names=MC_PARAMETERS) -> dict[str, tuple[float, float]]:
    """`name -> (lo, hi)`, `+-spread` relative around the plant's values."""
    base = plant.parameters()
    missing = [n for n in names if n not in base]
    if missing:
        raise ValueError(f"plant {type(plant).__name__} has no parameter(s) {missing}; known: {sorted(base)}")
    box = {}
    for n in names:
        a, b = base[n] * (1.0 - spread), base[n] * (1.0 + spread)
        box[n] = (min(a, b), max(a, b))
    return box


def summarise(res: SweepResult) -> dict:
    """Fraction stable (result code 0) and quantiles of the steady errors over the stable runs."""
    ok = res.result == 0
    table = {"samples": res.n, "stable": int(ok.sum()), "fraction_stable": float(ok.mean()),
             "quantiles": [float(q) for q in QUANTILES], "codes": {}}
    for code in sorted(set(res.result.tolist())):
        table["codes"][str(int(code))] = int(np.sum(res.result == code))
    for m in TABLE_METRICS:
        v = res.metrics[m][ok]
        table[m] = [float(np.quantile(v, q)) for q in QUANTILES] if v.size else [None] * len(QUANTILES)
    return table


def format_table(table: dict) -> str:
    head = "  " + f"{'metric [m]':24s}" + "".join(f"{'q' + format(q, 'g'):>12s}" for q in table["quantiles"])
    rows = [head]
    for m in TABLE_METRICS:
        vals = table[m]
        rows.append("  " + f"{m:24s}" + "".join(f"{v:12.4g}" if v is not None else f"{'-':>12s}" for v in vals))
    rows.append(f"  stable: {table['stable']}/{table['samples']} ({100 * table['fraction_stable']:.1f}%)"
                + "".join(f"; code {k}: {v}" for k, v in table["codes"].items() if k != "0"))
    return "\n".join(rows)


def montecarlo(plant, controller, samples: int, spread: float = 0.2, seed: int = 0, t1: float = 3.0, *,
               reference=None, names=MC_PARAMETERS, solver=DEFAULT_SOLVER, chunk_size: int = 64,
               metric_dt: float = 1e-4, bounds: Bounds = Bounds(), progress: bool = True) -> MonteCarloResult:
    """Draw `samples` plants with `names` uniform in `+-spread` around `plant`'s
    values, run them all with `controller` (one batched `ehsjax.sweep`), and
    summarise: fraction stable and quantiles `QUANTILES` of the steady maximum and
    RMS errors over the stable samples (steady window `[2, t1]`, or `[t1/2, t1]`)."""
    samples, spread = check_montecarlo(samples, spread)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got seed={seed!r}")
    t1 = check_horizon(t1)
    box = parameter_box(plant, spread, tuple(names))
    params = random_samples(box, samples, int(seed))
    res = sweep(plant, controller, params, reference, t1, solver=solver, chunk_size=chunk_size, metric_dt=metric_dt,
                bounds=bounds, progress=progress, with_margins=False)
    res.meta["montecarlo_box"] = {k: list(v) for k, v in box.items()}
    return MonteCarloResult(res, summarise(res), spread, int(seed))


def fig_montecarlo(mc: MonteCarloResult, metric: str = "max_abs_error_steady"):
    """Histogram of `log10` of a steady error metric over the stable samples; the
    number of unstable samples in the title."""
    import matplotlib

    if matplotlib.get_backend().lower() in ("", "agg"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = mc.sweep
    ok = res.result == 0
    v = res.metrics[metric][ok]
    fig, ax = plt.subplots(figsize=(7, 4))
    if v.size:
        lv = np.log10(np.maximum(v, 1e-300))
        ax.hist(lv, bins=max(5, min(40, int(np.sqrt(v.size)) + 1)), color="tab:purple", alpha=0.8)
        ax.axvline(np.log10(np.median(v)), color="k", ls="--", lw=1, label=f"median {np.median(v):.3g} m")
        ax.legend()
    ax.set_xlabel(f"log10 {metric} [m]")
    ax.set_ylabel("samples")
    ctrl = res.meta.get("controller", "")
    ax.set_title(f"Monte Carlo: {ctrl}, {res.n} plants, +-{100 * mc.spread:g}% on {', '.join(res.params)}\n"
                 f"stable {int(ok.sum())}/{res.n}", fontsize=9)
    fig.tight_layout()
    return fig


# ---- command line ---------------------------------------------------------------------
def cmd_montecarlo(args) -> int:
    from ._cli import CLIError, _atomic_write, _setup, _solver_from

    if not str(args.out).endswith(".npz"):
        raise CLIError(f"--out must end in .npz; got {args.out!r}")
    if args.plot is not None and not str(args.plot).endswith(".png"):
        raise CLIError(f"--plot must end in .png; got {args.plot!r}")
    samples, spread = check_montecarlo(args.samples, args.spread)
    if args.seed < 0:
        raise CLIError(f"--seed must be >= 0; got {args.seed}")
    if args.chunk_size <= 0:
        raise CLIError(f"--chunk-size must be positive; got {args.chunk_size}")
    t1 = check_horizon(args.t1)
    names = tuple(n.strip() for n in args.params.split(",") if n.strip())
    plant, controller, ref = _setup(args)
    print(f"ehsjax montecarlo: {controller.name!r} ({args.controller}) on preset {args.preset!r}, {samples} plants, "
          f"+-{100 * spread:g}% uniform on {list(names)}, seed {args.seed}, t1 = {t1:g} s")
    mc = montecarlo(plant, controller, samples, spread, args.seed, t1, reference=ref, names=names,
                    solver=_solver_from(args), chunk_size=args.chunk_size)
    mc.sweep.meta.update(preset=args.preset, controller_preset=args.controller)
    _atomic_write(args.out, mc.save, ".npz")
    print(format_table(mc.table))
    m = mc.sweep.meta
    print(f"(solver {m['solver']}; steady window {m['steady_window']}; metrics on a {m['metric_dt']:g} s grid; "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")
    if args.plot:
        fig = fig_montecarlo(mc)
        _atomic_write(args.plot, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")
        print(f"wrote {args.plot}")
    if args.json:
        doc = {"table": mc.table, "spread": spread, "seed": args.seed, "t1": t1, "controller": args.controller,
               "preset": args.preset, "box": m["montecarlo_box"]}
        _atomic_write(args.json, lambda tmp: open(tmp, "w").write(json.dumps(doc, indent=2)), ".json")
        print(f"wrote {args.json}")
    print(f"wrote {args.out}")
    return 0


def register_montecarlo(sub, add_common, add_solver):
    """Register `ehsjax montecarlo` (call from `ehsjax._cli_extra.register`)."""
    p = sub.add_parser("montecarlo", help="robustness: plant parameters uniform in +-spread, batched runs, quantiles")
    add_common(p)
    add_solver(p)
    p.add_argument("--samples", type=int, required=True, help="number of sampled plants")
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width, in (0, 1) (default 0.2 = +-20%%)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--t1", type=float, default=3.0, help="horizon [s] (default 3)")
    p.add_argument("--params", default=",".join(MC_PARAMETERS), help="comma-separated plant parameters to draw")
    p.add_argument("--chunk-size", type=int, default=64)
    p.add_argument("--out", required=True, help="FILE.npz (per-sample parameters, metrics, result codes, meta)")
    p.add_argument("--plot", default=None, help="histogram PNG")
    p.add_argument("--json", default=None, help="the summary table as JSON")
    p.set_defaults(func=cmd_montecarlo)
