"""What every ehsjax figure shares (the paper's figures and the study figures): the
colours of the designs, the stop marker, titles, legends, grids and y-scales.

Conventions, the same in every figure: axes carry units and a grid; legends sit
outside the data (to the right) and name controllers by their CLI names
(`ehsjax.CONTROLLERS`); titles say what was run (design, preset, horizon); a run
that stopped early (`sim.result != 0`) is marked with an x at its last finite
sample; the paper's reported error levels appear once each in the legend.
Figures use constrained layout, so a legend outside the axes stays inside the
saved image.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg") if matplotlib.get_backend().lower() in ("", "agg") else None
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

COLORS = {
    "pid": "tab:green",
    "bsc": "tab:blue",
    "adrc": "tab:brown",
    "proposed": "tab:red",
    "proposed-limited": "tab:orange",
    "proposed-revised": "tab:purple",
    "proposed-weights": "tab:pink",
    "proposed-valve": "tab:olive",
}
# Colours for curves that are not named designs (e.g. "paper gains" / "tuned gains" in a notebook).
_SPARE_COLORS = ("tab:cyan", "tab:pink", "tab:olive", "tab:gray", "black")
ZOOM_S = 0.6  # the first 0.6 s: the 0.25 m initial error, the slew and the settling of every design
STOP_MARKER = dict(marker="x", ms=9, mew=2.2, ls="none", zorder=6)


def label(name) -> str:
    # legends name a design by its CLI name (`ehsjax.CONTROLLERS`), as the tables do
    return str(name)


def colors_for(names) -> dict:
    spare = iter(_SPARE_COLORS * (1 + len(names) // len(_SPARE_COLORS)))
    return {n: COLORS[n] if n in COLORS else next(spare) for n in names}


def valid(sim):
    """Save-grid rows where the plant state is finite."""
    return np.all(np.isfinite(sim.x), axis=1)


def last_finite(ok, result):
    """Index of the last finite sample of a run that stopped early (`result != 0`), else None."""
    if result == 0 or not np.any(ok):
        return None
    return int(np.flatnonzero(ok)[-1])


def stop_handle():
    return Line2D([], [], color="k", label="run stopped early\n(last finite sample)", **STOP_MARKER)


def run_text(sim, preset=None, stop=False) -> str:
    """'preset paper, t1 = 6 s' from a result's `meta` (with `stop`: where a failed run stopped)."""
    parts = [f"preset {preset}"] if preset else []
    t1 = sim.meta.get("t1")
    if t1 is not None:
        parts.append(f"t1 = {t1:g} s")
    if stop and sim.result != 0:
        ok = np.isfinite(sim.error_metric)
        parts.append(f"stopped at {sim.t_metric[ok][-1] if ok.any() else 0.0:.3g} s (result code {sim.result})")
    return ", ".join(parts)


def legend_right(fig, handles, fontsize=8, **kw):
    return fig.legend(handles=handles, loc="outside right upper", fontsize=fontsize, frameon=False, **kw)


def stopped_label(name, s):
    if s.result == 0:
        return label(name)
    ok = np.isfinite(s.error_metric)
    t = s.t_metric[ok][-1] if ok.any() else 0.0
    return f"{label(name)} (stopped at {t:.3g} s)"


def grid(*axes):
    for ax in axes:
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)


def robust_ylim(ax, arrays, q=0.5, pad=0.12):
    """y-limits from the `q`..`100 - q` percentiles of the finite values (short spikes clip)."""
    vals = np.concatenate([np.ravel(a)[np.isfinite(np.ravel(a))] for a in arrays] or [np.zeros(0)])
    if vals.size == 0:  # nothing finite to scale by (e.g. every run failed): keep matplotlib's limits
        return
    lo, hi = np.percentile(vals, [q, 100 - q])
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    ax.set_ylim(lo - pad * span, hi + pad * span)


def symlog_for(ax, arrays_steady):
    """symlog y with the linear part just covering the steady range: steady motion stays
    linear and readable, the transient spikes (up to 20 m/s, 6e4 V) go logarithmic."""
    vals = np.concatenate([np.abs(np.ravel(a))[np.isfinite(np.ravel(a))] for a in arrays_steady] or [np.ones(1)])
    top = float(np.max(vals)) if vals.size and np.max(vals) > 0 else 1.0
    dec = 10 ** np.floor(np.log10(top))
    lin = next(m * dec for m in (1, 2, 5, 10) if m * dec >= top)  # the next 1-2-5 number
    ax.set_yscale("symlog", linthresh=lin, linscale=4.0)
    _symlog_ticks(ax, lin)
    return lin


def _symlog_ticks(ax, lin):
    """Ticks at 0, +-lin/2, +-lin inside the linear part and at the decades beyond it."""
    lo, hi = ax.get_ylim()
    ticks = [v for v in (-lin, -lin / 2, 0.0, lin / 2, lin) if lo <= v <= hi]
    labels = [f"{v:g}" for v in ticks]
    for sign in (-1, 1):
        edge = hi if sign > 0 else -lo
        k = int(np.floor(np.log10(lin))) + 1
        while 10.0**k <= edge:
            if 10.0**k >= 3 * lin:  # a label closer to +-lin would overlap it
                ticks.append(sign * 10.0**k)
                labels.append(f"${'-' if sign < 0 else ''}10^{{{k}}}$")
            k += 1
    order = np.argsort(ticks)
    ax.set_yticks(np.asarray(ticks)[order], np.asarray(labels)[order])
    ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())


def output_unit(meta) -> str:
    """The output's unit recorded in a result's meta (`meta["units"]`; files from before
    it was recorded are the EHS's: m)."""
    return (meta.get("units") or {}).get("output", "m")


def input_unit(meta) -> str:
    return (meta.get("units") or {}).get("input", "V")


