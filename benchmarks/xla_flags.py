"""XLA CPU flags that `import ehsjax` sets, against XLA's defaults, on the loops' programs,
each setting in fresh Python processes, in turn (`XLA_FLAGS` of each child as listed; the
package adds the flags it is not given):
- `--compare loops`: every while loop compiled as one function
  (`xla_cpu_small_while_loop_byte_threshold` of 2^40 bytes in `--xla_backend_extra_options`,
  what `import ehsjax` selects) against XLA's default threshold of 1 024 bytes, under which
  the loops' bodies run as one runtime call per operation;
- `--compare emitters`: `--xla_cpu_use_fusion_emitters=false` (the LLVM IR emitters, which
  `import ehsjax` selects) against `=true` (XLA's default, its MLIR emitters).

Each process (`proposed-revised` on preset `paper`, the default solver) runs, first call
(tracing, compilation, one run) and warm calls:
- `simulate` over 4 s (the README's quickstart), 3 warm calls with new gains;
- `sweep` of 64 configurations (the 7 gains +-20 %, seeded) over 1 s on both devices, 2 warm;
- the tuning cost's gradient in the 7 gains over 1 s by reverse mode (`closed_loop_cost.py`'s
  cost) and by the continuous adjoint (`ExponentialAdjoint()`, `tune`'s default), 2 warm each.
Warm: the median wall and CPU (`process_time`) seconds. The answers of the two settings are
compared: the simulation's error signal, every sweep member's steady RMS error, the gradients.

    python benchmarks/xla_flags.py --compare loops --repeat 2 --json docs/small_loops.json
    python benchmarks/xla_flags.py --compare emitters --repeat 2 --json docs/cpu_emitters.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from _common import emit, fresh_process_arguments, fresh_process_rounds, machine_record, median, timed_child

COMPARISONS = {
    "loops": {"one function per loop (what import ehsjax selects)": "",
              "XLA's default threshold, 1 024 bytes":
                  "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1024"},
    "emitters": {"LLVM IR emitters (what import ehsjax selects)": "--xla_cpu_use_fusion_emitters=false",
                 "MLIR emitters (XLA's default)": "--xla_cpu_use_fusion_emitters=true"},
}

CHILD = r"""
import json, os, sys, time
os.environ["XLA_FLAGS"] = sys.argv[1]
import numpy as np, jax, jax.numpy as jnp
import ehsjax as ej
from ehsjax.lowlevel import resolve, rollout_terms
sys.path.insert(0, sys.argv[3])
from _common import SWEPT, make_loop, sample_gains
plant, c, ref = make_loop("proposed-revised")
names = SWEPT["proposed-revised"]
row = {"xla_flags": os.environ["XLA_FLAGS"]}

def timed(key, f, warm):
    t, cp = time.perf_counter(), time.process_time()
    out = jax.block_until_ready(f(0))
    row[key] = {"first_call_s": time.perf_counter() - t, "wall_s": [], "cpu_s": []}
    for i in range(warm):
        t, cp = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(f(i + 1))
        row[key]["wall_s"].append(time.perf_counter() - t)
        row[key]["cpu_s"].append(time.process_time() - cp)
    return out

sim = timed("simulate, 4 s", lambda i: ej.simulate(plant, c.with_gains({"kappa1": 450.0 + 10 * i}), ref, t1=4.0), 3)
row["simulate, 4 s"]["steps"] = int(sim.stats["num_steps"])
row["simulate_error_signal"] = np.asarray(sim.error_metric).tolist()
sw = timed("sweep, 64 x 1 s", lambda i: ej.sweep(plant, c, sample_gains(c, names, 64), ref, t1=1.0), 2)
row["sweep_rms_error_steady"] = np.asarray(sw.metrics["rms_error_steady"]).tolist()
spec = tuple(resolve(plant, c, list(names)))
v0 = jnp.array([float(c.gains()[n]) for n in names])
ts = jnp.asarray(ej.metric_grid(1.0, 5e-4))
opts = ej.Options(bounds=ej.Bounds(enabled=False), metric_dt=5e-4)
cost = lambda v: jnp.log(rollout_terms(plant, c, spec, v, ref, 1.0, ts, opts, (0.5, 1.0))[0])
grad = jax.jit(jax.grad(cost))
g = timed("reverse-mode gradient, 1 s", lambda i: grad(v0), 2)
row["gradient"] = np.asarray(g).tolist()
adj = jax.jit(jax.grad(lambda v: jnp.log(rollout_terms(plant, c, spec, v, ref, 1.0, ts, opts, (0.5, 1.0),
                                                       adjoint=ej.ExponentialAdjoint())[0])))
g = timed("adjoint gradient, 1 s", lambda i: adj(v0), 2)
row["adjoint_gradient"] = np.asarray(g).tolist()
open(sys.argv[2], "w").write(json.dumps(row))
"""

TIMED = ("simulate, 4 s", "sweep, 64 x 1 s", "reverse-mode gradient, 1 s", "adjoint gradient, 1 s")


def _one(value: str, out: Path) -> dict:
    row = timed_child([sys.executable, "-c", CHILD, value, str(out), str(Path(__file__).parent)])
    child = json.loads(out.read_text())
    for key in TIMED:
        child[key]["warm_wall_s"], child[key]["warm_cpu_s"] = median(child[key]["wall_s"]), median(child[key]["cpu_s"])
    return {**row, **child}


def _compare(a: dict, b: dict) -> dict:
    """The largest differences between two processes' answers."""
    ea, eb = np.asarray(a["simulate_error_signal"]), np.asarray(b["simulate_error_signal"])
    ra, rb = np.asarray(a["sweep_rms_error_steady"]), np.asarray(b["sweep_rms_error_steady"])
    out = {"simulate_error_signal_max_abs_diff_m": float(np.max(np.abs(ea - eb))),
           "sweep_rms_error_steady_max_relative_diff": float(np.max(np.abs(ra - rb) / np.abs(rb)))}
    for key in ("gradient", "adjoint_gradient"):
        ga, gb = np.asarray(a[key]), np.asarray(b[key])
        out[f"{key}_max_diff_relative_to_largest"] = float(np.max(np.abs(ga - gb)) / np.max(np.abs(gb)))
    return out


def main():
    args = fresh_process_arguments(__doc__, 2, "settings", choices={"--compare": tuple(COMPARISONS)})
    settings = COMPARISONS[args.compare]
    doc = {"machine": machine_record(), "loop": "proposed-revised, preset paper, the default solver",
           "compare": args.compare, "settings": fresh_process_rounds(settings, _one, args.repeat, ".json")}
    for s in doc["settings"].values():
        for key in TIMED:
            s[key] = {f"median_{m}": median([r[key][m] for r in s["runs"]])
                      for m in ("first_call_s", "warm_wall_s", "warm_cpu_s")}
    chosen, default = (doc["settings"][k] for k in settings)
    doc["answers_compared"] = _compare(chosen["runs"][0], default["runs"][0])
    for s in doc["settings"].values():
        for r in s["runs"]:
            r.pop("simulate_error_signal")
    doc["xla_default_over_chosen"] = {key: {m: default[key][f"median_{m}"] / chosen[key][f"median_{m}"]
                                            for m in ("first_call_s", "warm_cpu_s")} for key in TIMED}
    emit(doc, args.json)


if __name__ == "__main__":
    main()
