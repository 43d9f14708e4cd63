"""How long the first call of `simulate`, `sweep` and `tune` takes in a fresh process
(tracing, XLA compilation and one run), and a second call with new values.

Each round starts one Python process per call, in turn; each process imports ehsjax,
builds `proposed-revised` on preset `paper` and times:

- `simulate`: the README quickstart, t1 = 4 s; then again with kappa1 = 510;
- `sweep`: 8 configurations of kappa1 in [400, 600], t1 = 1 s; then kappa1 in [450, 650];
- `tune`: 3 steps over t1 = 1 s (7 gains, one start, reverse mode: `tune`'s default gradient
  when the kept files were measured); then 3 steps from kappa1 = 510
  (its second call reuses the programs the first compiled);
- `tune_robust`: PID, Kp, 4 training plants, 2 steps over t1 = 0.5 s, no certificate (reverse
  mode, as for `tune`); then from Kp x 1.1.

`--cache` runs every call twice per round with JAX's persistent compilation cache in a new,
empty folder (`JAX_COMPILATION_CACHE_DIR`): the first process compiles and writes the
cache ("cold"), the second reads it ("warm"). Without it, no process uses the cache.

`--compare DIR` also times ehsjax imported from another checkout (e.g. a `git worktree`
of an earlier commit), each call with the two versions in turn in every round, so that
they are measured on the same machine at the same time; the record names the folder and
its commit.

    git worktree add /tmp/before <commit>
    python benchmarks/first_calls.py --repeat 2 --compare /tmp/before --json docs/first_calls.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import check_json_path, child_env, emit, git_head, log, machine_record

CHILD = r"""
import inspect, json, sys, time
import diffrax
import numpy as np
t0 = time.perf_counter()
import ehsjax as ej
t_import = time.perf_counter() - t0
plant = ej.ehs_preset("paper")
c = ej.make_controller("proposed-revised", plant)
kind = sys.argv[1]
def run(c, shift):
    if kind == "simulate":
        s = ej.simulate(plant, c, t1=4.0)
        return {"max_abs_error_steady": s.metrics["max_abs_error_steady"], "num_steps": s.stats["num_steps"]}
    if kind == "sweep":
        r = ej.sweep(plant, c, {"kappa1": np.linspace(400.0, 600.0, 8) + shift}, t1=1.0)
        return {"rms_error_steady": [float(v) for v in r.metrics["rms_error_steady"]]}
    if kind == "tune":  # reverse mode, as the kept files measured it
        r = ej.tune(plant, c, t1=1.0, steps=3, adjoint=diffrax.RecursiveCheckpointAdjoint())
        return {"cost_history": [float(np.min(v)) for v in r.history["cost"]]}
    pid = ej.PID() if shift == 0.0 else ej.PID().with_gains({"Kp": 1.1 * float(ej.PID().Kp)})
    # reverse mode, as the kept files measured it (versions before `adjoint=` had only that)
    has_adjoint = "adjoint" in inspect.signature(ej.tune_robust).parameters
    kw = {"adjoint": diffrax.RecursiveCheckpointAdjoint()} if has_adjoint else {}
    r = ej.tune_robust(plant, pid, ej.Spec(e_max=1e-3, u_max=500.0), ("Kp",), train_samples=4, steps=2, t1=0.5,
                       certify_samples=0, **kw)
    return {"cost_history": [float(v) for v in r.history["cost"]]}
t = time.perf_counter(); first = run(c, 0.0); t_first = time.perf_counter() - t
t = time.perf_counter(); second = run(c.with_gains({"kappa1": 510.0}), 50.0); t_second = time.perf_counter() - t
print(json.dumps({"import_s": t_import, "first_call_s": t_first, "second_call_s": t_second,
                  "first": first, "second": second, "ehsjax_file": ej.__file__}))
"""

KINDS = ("simulate", "sweep", "tune", "tune_robust")


def _child(kind: str, source: Path | None, cache: str | None = None) -> dict:
    env = child_env(cache)
    if source is not None:
        env["PYTHONPATH"] = str(source) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    load = os.getloadavg()[0]
    # From a neutral folder: `python -c` puts the working folder first on the path.
    out = subprocess.run([sys.executable, "-c", CHILD, kind], capture_output=True, text=True, check=True, env=env,
                         cwd=tempfile.gettempdir())
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["load_average_1_min_at_start"] = load
    return row


def _summary(rows: list[dict]) -> dict:
    return {"first_call_s": min(x["first_call_s"] for x in rows),
            "second_call_s": min(x["second_call_s"] for x in rows),
            "median_first_call_s": float(np.median([x["first_call_s"] for x in rows])), "runs": rows}


def _key(version: str, mode: str | None) -> str:
    return version if mode is None else f"{version} ({mode} cache)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="rounds; each runs every call once, in a new process")
    ap.add_argument("--compare", default=None, help="also time ehsjax imported from this checkout")
    ap.add_argument("--cache", action="store_true", help="each call cold and warm with JAX's persistent cache")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    if a.repeat < 1:
        raise SystemExit(f"--repeat must be >= 1; got {a.repeat}")
    other = Path(a.compare).resolve() if a.compare else None
    if other is not None and not (other / "ehsjax" / "__init__.py").is_file():
        raise SystemExit(f"--compare: no ehsjax package in {str(other)!r}")
    versions = {"installed": None} | ({str(other): other} if other else {})
    modes = ("cold", "warm") if a.cache else (None,)
    runs = {_key(v, m): {k: [] for k in KINDS} for v in versions for m in modes}
    for r in range(a.repeat):
        for k in KINDS:
            for v, source in versions.items():
                with tempfile.TemporaryDirectory() as cache:
                    for m in modes:
                        row = _child(k, source, cache if a.cache else None)
                        runs[_key(v, m)][k].append(row)
                        log(f"round {r}: {k} ({_key(v, m)}): first {row['first_call_s']:.2f} s, "
                            f"second {row['second_call_s']:.2f} s")
    doc = {
        "what": " ".join(__doc__.split("\n\n")[0].split()),
        "machine": machine_record(),
        "versions": {v: {"folder": str(s) if s else "the installed ehsjax", "git_head": git_head(s)}
                     for v, s in versions.items()},
        "reported": "the fastest process of each call and version (the least disturbed by other jobs)",
        "calls": {v: {k: _summary(rows) for k, rows in per.items()} for v, per in runs.items()},
    }
    if a.cache:
        doc["cache"] = ("JAX's persistent compilation cache: per round, call and version a new empty folder; "
                        "'cold' compiled and wrote it, 'warm' was the next process and read it")
        doc["warm_over_cold_first_call"] = {
            v: {k: doc["calls"][_key(v, "warm")][k]["first_call_s"] / doc["calls"][_key(v, "cold")][k]["first_call_s"]
                for k in KINDS} for v in versions}
    if other is not None and not a.cache:
        doc["first_call_ratio_compared_over_installed"] = {
            k: doc["calls"][str(other)][k]["first_call_s"] / doc["calls"]["installed"][k]["first_call_s"]
            for k in KINDS}
    emit(doc, a.json)


if __name__ == "__main__":
    main()
