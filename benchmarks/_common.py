"""What the benchmark scripts share: the benchmark loops, the gains they sweep, the
machine record, interleaved timing, and the one way they write their JSON.

A script run as `python benchmarks/NAME.py` has `benchmarks/` on its import path, so
`from _common import ...` needs no path set-up. Everything here uses the public
`ehsjax` names only, as a user's script would.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np

import ehsjax as ej
from ehsjax.app import json_text, write_json

# loop name -> (plant preset, controller name)
LOOPS = {
    "pid": ("paper", "pid"),
    "bsc": ("paper", "bsc"),
    "proposed-revised": ("paper", "proposed-revised"),
    "proposed-valve": ("valve", "proposed-valve"),
}

# gains a sweep varies per loop (+-20 % around the defaults in the benchmarks)
SWEPT = {
    "pid": ["Kp", "Ki", "Kd"],
    "bsc": ["kappa1", "kappa2", "kappa3", "eta1", "eta2", "eta3"],
    "proposed-revised": ["kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3"],
    "proposed-valve": ["kappa1", "kappa2", "kappa3", "kappa4", "omega2", "omega3", "omega4", "gamma2", "gamma3",
                       "gamma4"],
}


def sample_gains(controller, names, n: int, seed: int = 0, spread: float = 0.2) -> dict[str, np.ndarray]:
    """`n` configurations with every named gain uniform in `+-spread` around its value, seeded."""
    base = controller.gains()
    rng = np.random.default_rng(seed)
    return {k: float(base[k]) * rng.uniform(1.0 - spread, 1.0 + spread, size=n) for k in names}


def make_loop(name: str):
    """`(plant, controller, reference)` of one of `LOOPS`."""
    preset, controller = LOOPS[name]
    plant = ej.ehs_valve_preset() if preset == "valve" else ej.ehs_preset(preset)
    return plant, ej.make_controller(controller, plant), ej.paper_reference()


def git_head(folder=None) -> str | None:
    """The commit checked out in `folder` (default: this repository), or None."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                              cwd=folder or os.path.dirname(os.path.abspath(__file__))).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def machine_record() -> dict:
    """Where and with what a benchmark ran (with the commit the working tree started from)."""
    import diffrax
    import equinox
    import jaxlib
    import optax
    import scipy

    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "os_cpu_count": os.cpu_count(),
        "jax_devices": [str(d) for d in jax.devices()],
        "jax_backend": jax.default_backend(),
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
        "load_average_1_5_15_min_at_start": load,
        "versions": {"ehsjax": ej.__version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
                     "diffrax": diffrax.__version__,
                     "equinox": equinox.__version__, "optax": optax.__version__, "numpy": np.__version__,
                     "scipy": scipy.__version__},
        "git_head": git_head(),
        "note": "the working tree may hold uncommitted changes",
    }


def log(*a):
    """Progress on stderr, so that stdout carries only the JSON."""
    print(*a, file=sys.stderr, flush=True)


def interleaved(fns: dict, repeat: int, label: str = "", settle: float = 0.3) -> dict:
    """Call every zero-argument function once (the first call: compile + run), then
    `repeat` rounds calling each in turn. Returns `{key: {"first_s", "wall_s": [...],
    "cpu_s": [...], "out": last output}}` (wall: `perf_counter`, CPU: `process_time`).
    Each timed call starts after `settle` seconds of idling, so that work left over from
    the previous call on other threads (XLA frees a program's buffers after
    `block_until_ready` returns) is not counted in the next one's CPU time."""
    res = {}
    for k, f in fns.items():
        t0 = time.perf_counter()
        out = jax.block_until_ready(f())
        res[k] = {"first_s": time.perf_counter() - t0, "wall_s": [], "cpu_s": [], "out": out}
        log(f"  {label} {k}: first call {res[k]['first_s']:.2f} s")
    for r in range(repeat):
        for k, f in fns.items():
            time.sleep(settle)
            t0, c0 = time.perf_counter(), time.process_time()
            out = jax.block_until_ready(f())
            res[k]["wall_s"].append(time.perf_counter() - t0)
            res[k]["cpu_s"].append(time.process_time() - c0)
            res[k]["out"] = out
        log(f"  {label} round {r + 1}/{repeat} done")
    return res


def child_env(cache: str | None = None) -> dict:
    """This process's environment for a timed child, without any JAX persistent-cache
    setting, and with `JAX_COMPILATION_CACHE_DIR=cache` where `cache` is given."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    if cache is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    return env


def timed_child(cmd: list[str], env: dict | None = None) -> dict:
    """Run `cmd` as a fresh process (stdout discarded; `env` its environment, default
    this one's): its wall time from here, its CPU time and the peak resident memory of
    the largest child so far (`resource`), and the 1-minute load average at the start."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "peak_rss_gib_of_the_largest_child_so_far": after.ru_maxrss / 2**20, "load_average_1_min_at_start": load}


def fresh_process_arguments(doc: str, repeat: int, what: str, cache: bool = False, choices: dict | None = None):
    """The `--repeat` and `--json` arguments of a fresh-process timing script, checked
    (and `--cache` where `cache`; each `{option: values}` of `choices`, required)."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    for option, values in (choices or {}).items():
        ap.add_argument(option, choices=values, required=True)
    ap.add_argument("--repeat", type=int, default=repeat, help=f"rounds (each runs both {what}, in turn)")
    if cache:
        ap.add_argument("--cache", action="store_true", help="each setting cold and warm with JAX's persistent cache")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    check_json_path(args.json)
    if args.repeat < 1:
        raise SystemExit(f"--repeat must be >= 1; got {args.repeat}")
    return args


def fresh_process_rounds(settings: dict, one, repeat: int, suffix: str = "") -> dict:
    """`repeat` rounds, each calling `one(extra_flags, path)` once per setting in turn (a
    fresh process each, see `timed_child`), `path` a new name in a temporary folder ending
    in `suffix`. Returns `{setting: {"extra_flags", "runs": [rows], "median_wall_s",
    "median_cpu_s"}}`."""
    import tempfile

    out = {k: {"extra_flags": v, "runs": []} for k, v in settings.items()}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeat):
            for i, (name, extra) in enumerate(settings.items()):
                row = one(extra, Path(tmp) / f"round{r}_setting{i}{suffix}")
                out[name]["runs"].append(row)
                log(f"round {r}: {name}: {row['wall_s']:.1f} s wall, {row['cpu_s']:.1f} s CPU")
    for s in out.values():
        s["median_wall_s"] = median([x["wall_s"] for x in s["runs"]])
        s["median_cpu_s"] = median([x["cpu_s"] for x in s["runs"]])
    return out


def compare_gradients(doc: dict, rev: dict, adj: dict) -> dict:
    """Add to `doc` how a tuning run with reverse mode (`rev`, a `fresh_process_rounds`
    setting) and one with the continuous adjoint (`adj`) compare: the wall-time ratio of
    their medians, and the largest relative differences of the first rounds' cost
    histories and tuned gains."""
    doc["reverse_over_adjoint_wall"] = rev["median_wall_s"] / adj["median_wall_s"]
    h_r, h_a = np.array(rev["runs"][0]["cost_history"]), np.array(adj["runs"][0]["cost_history"])
    doc["largest_relative_difference_of_the_cost_histories"] = float(np.max(np.abs(h_a - h_r) / np.abs(h_r)))
    g_r, g_a = rev["runs"][0]["gains"], adj["runs"][0]["gains"]
    doc["largest_relative_difference_of_the_tuned_gains"] = max(abs(g_a[k] - g_r[k]) / abs(g_r[k]) for k in g_r)
    return doc

def median(v):
    return float(np.median(v)) if len(v) else None


# ---- JSON ---------------------------------------------------------------------------------
def check_json_path(path: str | None, flag: str = "--json") -> str | None:
    """Refuse, before anything is measured, an output that is not a `.json` file in an
    existing folder (`None` passes: nothing is written)."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix != ".json":
        raise SystemExit(f"{flag} must name a .json file; got {path!r}")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise SystemExit(f"{flag}: folder {str(folder)!r} does not exist")
    return path


def emit(doc: dict, path: str | None = None, *, show: bool = True) -> str:
    """`doc` as strict JSON (`ehsjax.app.json_text`: a non-finite number is written as
    null and a `notes` entry names its key), written atomically to `path` when given
    (`ehsjax.app.write_json`); returns the text and, with `show`, prints it on stdout.
    Called after every section of a long run (`show=False`), an interrupted run keeps
    what it had."""
    text = write_json(path, doc) if path is not None else json_text(doc)
    if show:
        print(text, flush=True)
    return text
