"""`ehsjax reproduce`: Section 5 - PID, BSC and the proposed controller on one preset."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ._analysis import estimation_errors, true_terms_along
from ._closed_loop import DEFAULT_SOLVER, simulate
from ._metrics import RESULT_CODES
from ._plant import PRESET_NOTES, ehs_preset
from ._presets import CONTROLLER_NOTES, make_controller
from ._reference import paper_reference

PAPER_REPORTED = {"pid": 1.15e-4, "bsc": 2.5e-5}
PAPER_TEXT = {
    "pid": "+-1.15e-4 m",
    "bsc": "+-2.5e-5 m",
    "proposed": '"nearly similar" to BSC',
    "proposed-limited": "(variant, not in the paper)",
    "proposed-revised": "(variant, not in the paper)",
}
DEFAULT_T1 = 6.0


def run_reproduce(out: str | Path, preset: str = "paper", t1: float = DEFAULT_T1, gains: dict | None = None,
                  plant_overrides: dict | None = None, reference=None, solver=DEFAULT_SOLVER, figures: bool = True,
                  controllers=("pid", "bsc", "proposed", "proposed-limited", "proposed-revised"), log=print) -> dict:
    """Run the comparison of Section 5, write `metrics.json` and figures into `out`.

    `gains` (a gains file's contents) apply to the proposed controllers (both
    variants); names the PID or BSC know are applied to them too.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plant = ehs_preset(preset, **(plant_overrides or {}))
    reference = paper_reference() if reference is None else reference
    sims = {}
    timings = {}
    for name in controllers:
        c = make_controller(name, plant)
        if gains:
            mine = {k: v for k, v in gains.items() if k in c.gain_names()}
            if name.startswith("proposed"):
                unknown = [k for k in gains if k not in c.gain_names()]
                if unknown:
                    raise ValueError(f"unknown gain name(s) {unknown} for the proposed controller")
            c = c.with_gains(mine) if mine else c
        t0 = time.perf_counter()
        s = simulate(plant, c, reference, t1, solver=solver)
        timings[name] = time.perf_counter() - t0
        s.extra = true_terms_along(plant, s)
        sims[name] = s
        log(f"  {name:17s} {RESULT_CODES[s.result].split(':')[0]:8s} ({s.stats['num_steps']} steps, "
            f"{timings[name]:.1f} s incl. compile)")
    first = next(iter(sims.values()))
    metrics = {
        "preset": preset,
        "preset_note": PRESET_NOTES.get(preset, ""),
        "t1": t1,
        "steady_window": first.meta["steady_window"],
        "transient_window": first.meta["transient_window"],
        "metric_grid_dt": first.meta["metric_dt"],
        "solver": solver.describe(),
        "reference": reference.to_dict(),
        "controllers": {},
        "controller_notes": {k: CONTROLLER_NOTES[k] for k in sims},
        "paper": dict(PAPER_REPORTED),
        "wall_time_s": timings,
    }
    for name, s in sims.items():
        m = dict(s.metrics)
        m["result"] = RESULT_CODES[s.result]
        m["num_steps"] = s.stats["num_steps"]
        if "xhat" in s.diagnostics:
            m["max_abs_estimation_error_steady"] = estimation_errors(plant, s, s.meta["steady_window"])
        if s.result != 0:
            ok = np.isfinite(s.error_metric) & np.isfinite(s.u_metric)
            last = int(np.nonzero(ok)[0][-1]) if ok.any() else 0
            rows = np.nonzero(np.all(np.isfinite(s.x), axis=1))[0]
            j = int(rows[-1]) if rows.size else 0
            m["stopped_at_s"] = float(s.t_metric[last])
            m["state_at_stop"] = {"t_s": float(s.t[j]), "x_m": float(s.x[j, 0]), "v_m_per_s": float(s.x[j, 1]),
                                  "max_abs_u_before_stop_V": float(np.max(np.abs(s.u_metric[ok]))) if ok.any() else None}
        metrics["controllers"][name.replace("-", "_")] = m
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_json_default))
    if figures:
        _figures(out, sims, preset)
    return metrics


def _json_default(o):
    if isinstance(o, float | np.floating):
        return float(o)
    return str(o)


def _figures(out: Path, sims: dict, preset: str):
    import matplotlib.pyplot as plt

    from . import _plot

    figs = {
        "fig2_tracking.png": _plot.fig_tracking(sims, preset),
        "fig3_velocity.png": _plot.fig_velocity(sims, preset),
        "fig4_load_force.png": _plot.fig_force(sims, preset),
        "fig5_control.png": _plot.fig_control(sims, preset),
    }
    prop = {k: s for k, s in sims.items() if "xhat" in s.diagnostics}
    # The NN/observer figures for the variant that ran to the end (else the literal one).
    for name, s in prop.items():
        tag = name.replace("-", "_")
        figs[f"fig6_estimates_{tag}.png"] = _plot.fig_estimates(s, name, preset)
        figs[f"fig7_theta_{tag}.png"] = _plot.fig_theta(s, name, preset)
        figs[f"fig8_positive_part_{tag}.png"] = _plot.fig_positive_part(s, name, preset)
        figs[f"fig9_approximation_{tag}.png"] = _plot.fig_approximation(s, name, preset)
    for fname, fig in figs.items():
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)


def format_table(metrics: dict) -> str:
    rows = []
    head = f"{'controller':18s} {'max|e| steady [m]':>18s} {'rms e steady [m]':>17s} {'peak|e| 0-1 s [m]':>18s} {'max|u| [V]':>11s} {'ok':>4s}   paper"
    rows.append(head)
    rows.append("-" * len(head))
    for name, m in metrics["controllers"].items():
        key = name.replace("_", "-")
        rows.append(
            f"{key:18s} {m['max_abs_error_steady']:18.3e} {m['rms_error_steady']:17.3e} "
            f"{m['peak_abs_error_transient']:18.3e} {m['max_abs_u']:11.3g} {'yes' if m['success'] else 'NO':>4s}   "
            f"{PAPER_TEXT.get(key, '')}"
        )
        if not m["success"]:
            rows.append(f"{'':18s} -> {m['result']}" + (f" at t = {m['stopped_at_s']:.3f} s" if "stopped_at_s" in m else ""))
            st = m.get("state_at_stop")
            if st:
                rows.append(f"{'':18s}    last saved state: t = {st['t_s']:.3f} s, x = {st['x_m']:.3f} m, "
                            f"v = {st['v_m_per_s']:.1f} m/s, max |u| so far {st['max_abs_u_before_stop_V']:.3g} V")
        if "max_abs_estimation_error_steady" in m and m["success"]:
            est = ", ".join(f"{v:.3g}" for v in m["max_abs_estimation_error_steady"])
            rows.append(f"{'':18s} max |x_k - xhat_k| steady (x1 [m], x2 [m/s], x3 [N]): {est}")
    s = metrics["solver"]
    sol = (f"{s['method']} adaptive rtol={s['rtol']:g} atol={s['atol']:g}" if "rtol" in s
           else f"{s['method']} fixed dt={s['dt']:g} s")
    rows.append("")
    rows.append(
        f"How obtained: preset {metrics['preset']!r} ({metrics['preset_note']}); solver {sol}; "
        f"t1 = {metrics['t1']:g} s; steady window [{metrics['steady_window'][0]:g}, {metrics['steady_window'][1]:g}] s; "
        f"transient [0, 1] s; error and u sampled every {metrics['metric_grid_dt']:g} s by dense output; "
        "continuous-time control (no sampling, no noise)."
    )
    return "\n".join(rows)
