"""The loosest solver tolerance that keeps a loop's error signal within a given distance
of a tight reference, checked on the loop as given and on members of a batch.

The default solver's rtol = atol = 1e-9 is what the package's most demanding loop (the
PID) needs for 1e-8 m; other loops need less, but how much less can change across a
batch (`proposed-revised` as given meets 1e-8 m at 1e-6, some of its configurations with
the gains +-20 % only at 1e-7). `tolerance_search` measures that for the user's own loop
before a large sweep: for each candidate rtol (loosest first) it runs the checked
members with the options' solver at `rtol = atol = candidate`, compares the error
signal `e = x1 - x1d` on the metric grid with the tight reference's, and returns the
first candidate that keeps every checked member within `within` and finishing.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .._core._validate import check_integer, check_real
from .._loop._continuous import simulate
from .._loop._options import DEFAULT_OPTIONS, REFERENCE_SOLVER, SCALED_REFERENCE_SOLVER, Options, check_horizon
from .._plant._base import plant_reference
from ._params import configure, resolve, validate_values

DEFAULT_RTOLS = (1e-6, 1e-7, 1e-8, 1e-9)
DEFAULT_MEMBERS = 4


def tolerance_search(plant, controller, reference=None, t1: float = 1.0, *, params: dict | None = None,
                     members: int = DEFAULT_MEMBERS, seed: int = 0, within: float = 1e-8, rtols=DEFAULT_RTOLS,
                     options: Options = DEFAULT_OPTIONS) -> dict:
    """The loosest `rtol` (with `atol = rtol`) of `options.solver`'s adaptive method that
    keeps the error signal of every checked member within `within` (in the output's
    units, m for the EHS) of the tight reference on `[0, t1]`, every run finishing.

    The members checked are the loop as given and, with `params` (name -> equal-length
    arrays, as for [`sweep`][ehsjax.sweep]), `members` of its configurations drawn without
    replacement (seeded by `seed`). Only those are checked: a sweep run at the answer's
    `options` is as close as they are only where its other members behave like them.
    The reference is `REFERENCE_SOLVER`, or where it does not finish,
    `SCALED_REFERENCE_SOLVER` (Dopri8 at rtol = atol = 1e-12 on the scaled states).
    Candidates are tried from the loosest; each costs one compilation and one run per
    member.

    Returns a dict: `rtol` (None if no candidate passes), `options` (the given options
    with that solver; None with it), `solver` (its `describe()`), `steps` (per candidate
    tried: `rtol` and the median steps of the checked members), `rows` (per member and
    candidate: result code, steps, `max |e - e_ref|`, pass), `members` (the checked
    configurations), `references` (per member: the solver used, its steps, result), and
    how it was obtained (`t1`, `within`, `metric_dt`, `wall_s`).
    """
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    checked, rtols, within = _check_search(plant, controller, params, members, seed, within, rtols, options)
    options.check(t1)
    start = time.perf_counter()
    refs, ref_rows = [], []
    for label, p, c in checked:
        sim, row = _reference_run(p, c, reference, t1, options)
        refs.append(sim)
        ref_rows.append({"member": label, **row})
    rows, steps, chosen = _candidates(checked, refs, reference, t1, within, rtols, options)
    return {
        "rtol": None if chosen is None else chosen.solver.rtol,
        "options": chosen,
        "solver": None if chosen is None else chosen.solver.describe(),
        "steps": steps, "rows": rows, "members": [m[0] for m in checked], "references": ref_rows,
        "spec": (f"every checked member finishes (code 0) with max |e - e_ref| <= {within:g} on the "
                 f"{options.metric_dt:g} s metric grid over [0, {t1:g}] s"),
        "t1": t1, "within": within, "metric_dt": options.metric_dt, "candidates": list(rtols),
        "unchecked": [r["member"] for r, s in zip(ref_rows, refs, strict=True) if s is None],
        "wall_s": time.perf_counter() - start,
    }


def _candidates(checked, refs, reference, t1, within, rtols, options):
    """`(rows, steps, options of the loosest passing candidate or None)`, loosest first."""
    usable = [i for i, r in enumerate(refs) if r is not None]
    rows, steps = [], []
    for rtol in rtols if usable else ():
        opts = dataclasses.replace(options, solver=dataclasses.replace(options.solver, rtol=rtol, atol=rtol))
        ok, counts = True, []
        for i in usable:
            label, p, c = checked[i]
            sim = simulate(p, c, reference, t1, options=opts, save_dt=t1)
            good = sim.result == 0
            d = float(np.max(np.abs(np.asarray(sim.error_metric) - np.asarray(refs[i].error_metric)))) if good \
                else math.inf
            passed = good and d <= within
            rows.append({"member": label, "rtol": rtol, "result": int(sim.result), "steps": int(sim.stats["num_steps"]),
                         "max_abs_e_minus_e_ref": d, "pass": passed})
            counts.append(int(sim.stats["num_steps"]))
            ok = ok and passed
        steps.append({"rtol": rtol, "median_steps": float(np.median(counts))})
        if ok:
            return rows, steps, opts
    return rows, steps, None


def _reference_run(plant, controller, reference, t1, options):
    """`(Simulation or None, record)`: the tight reference of one member."""
    tries = []
    for solver in (REFERENCE_SOLVER, SCALED_REFERENCE_SOLVER):
        sim = simulate(plant, controller, reference, t1, options=dataclasses.replace(options, solver=solver),
                       save_dt=t1)
        tries.append({"solver": solver.text(), "steps": int(sim.stats["num_steps"]), "result": int(sim.result)})
        if sim.result == 0:
            return sim, {"used": tries[-1], "tries": tries}
    return None, {"used": None, "tries": tries}


def _check_search(plant, controller, params, members, seed, within, rtols, options):
    """`(checked members, rtols loosest first, within)`, every input checked first."""
    if not isinstance(options, Options):
        raise ValueError(f"options must be an ehsjax.Options; got {options!r}")
    if not options.solver.adaptive:
        raise ValueError(f"tolerance_search needs an adaptive solver (rtol and atol set); got {options.solver.text()}")
    within = check_real("within (largest |e - e_ref|)", within, lo=0.0, lo_open=True)
    if not isinstance(rtols, list | tuple):
        raise ValueError(f"rtols must be a list or tuple of positive tolerances; got {rtols!r}")
    rtols = [check_real("candidate rtol", r, lo=0.0, lo_open=True, hi=1.0, hi_open=True) for r in rtols]
    if not rtols:
        raise ValueError("rtols must name at least one candidate tolerance")
    rtols = sorted(set(rtols), reverse=True)
    members = check_integer("members", members, minimum=0)
    seed = check_integer("seed", seed, minimum=0)
    checked = [("as given", plant, controller)]
    if params is None:
        return checked, rtols, within
    if not isinstance(params, dict) or not params:
        raise ValueError(f"params must be a non-empty dict of name -> array of values; got {params!r}")
    names = list(params)
    addresses = resolve(plant, controller, names)
    columns = [np.asarray(params[k], dtype=np.float64) for k in names]
    validate_values(plant, controller, addresses, columns)
    n = {c.shape[0] for c in columns}
    if len(n) != 1:
        raise ValueError(f"every sweep parameter needs the same number of values; got "
                         f"{ {k: int(c.shape[0]) for k, c in zip(names, columns, strict=True)} }")
    n = n.pop()
    picks = np.sort(np.random.default_rng(seed).choice(n, size=min(members, n), replace=False))
    for i in picks:
        row = [float(col[i]) for col in columns]
        p, c = configure(plant, controller, addresses, row)  # as `sweep` sets them
        checked.append((f"configuration {int(i)}: " + ", ".join(f"{k}={v:.6g}" for k, v in zip(names, row)), p, c))
    return checked, rtols, within
