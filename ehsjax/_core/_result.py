"""What every result object of ehsjax can do: `save`, `ehsjax.load`, `summary`,
`repr`, `to_dataframe` and `plot`.

The file format (one `.npz`, version `FORMAT_VERSION`):

- every array of the result is one entry of the archive (numeric or string dtype,
  never an object array);
- the entry `__ehsjax__` holds strict JSON: `{"format": "ehsjax.result", "version",
  "kind", "ehsjax_version", "fields"}`, where `fields` is the result's fields with
  each array replaced by `{"__array__": entry}`, non-finite floats by
  `{"__float__": "inf"}` (or `"-inf"`, `"nan"`), tuples by `{"__tuple__": [...]}`,
  dicts whose keys are not plain strings by `{"__items__": [[key, value], ...]}` and
  ehsjax's own records (a `Spec`, an observer state, a nested result) by
  `{"__object__": "module:Class", "fields": {...}}`.

Loading reads the archive with `np.load(allow_pickle=False)`: a result file cannot
run code. A class named in a file is only looked up among ehsjax's already imported
modules (never imported because a file names it). Writing goes through a temporary
file in the same folder and a rename: nothing half-written is left at the path.

Figures live on the application floor (matplotlib): it registers one plotting
function per result kind (`register_plotter`) when `ehsjax` is imported, and
`.plot()` calls it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ._validate import is_integer

FORMAT = "ehsjax.result"
FORMAT_VERSION = 1
HEADER = "__ehsjax__"

_KINDS: dict[str, type] = {}
_PLOTTERS: dict[str, object] = {}
_NAMERS: list = []  # the application floor's `(meta, p) -> state names` (plant names where it knows them)


_UNITERS: list = []  # the application floor's `meta -> (output unit, input unit)`


def register_units(fn) -> None:
    """Make `fn(meta) -> (output unit, input unit)` give the units of results' summaries."""
    _UNITERS[:] = [fn]


def register_state_namer(fn) -> None:
    """Make `fn(meta, p) -> names` give the state names of results' tables."""
    _NAMERS[:] = [fn]


def _state_names(meta: dict, p: int) -> list[str]:
    if _NAMERS:
        names = list(_NAMERS[0](meta, p))
        if len(names) == p:
            return names
    return [f"x{i + 1}" for i in range(p)]


def register_plotter(kind: str, fn) -> None:
    """Make `fn(result, **kwargs) -> Figure` the `.plot()` of results of class `kind`."""
    _PLOTTERS[kind] = fn


def result_kinds() -> dict[str, type]:
    """Class name -> class of every result that can be saved and loaded."""
    return dict(_KINDS)


# ---- encoding --------------------------------------------------------------------------
class _Writer:
    def __init__(self, key_of):
        self.arrays: dict[str, np.ndarray] = {}
        self.key_of = key_of

    def array(self, a, path: tuple) -> dict:
        a = np.asarray(a)
        if a.dtype.kind not in "biufcUS":
            raise ValueError(f"cannot save field {_dotted(path)!r}: arrays of dtype {a.dtype} are not supported "
                             "(numbers and strings only)")
        key = self.key_of(path) or _dotted(path)
        base, i = key, 1
        while key in self.arrays or key == HEADER:
            i += 1
            key = f"{base}#{i}"
        self.arrays[key] = a
        return {"__array__": key}

    def encode(self, o, path: tuple):
        if o is None or isinstance(o, bool | str):
            return o
        if isinstance(o, np.bool_):
            return bool(o)
        if isinstance(o, int | np.integer):
            return int(o)
        if isinstance(o, float | np.floating):
            v = float(o)
            if math.isfinite(v):
                return v
            return {"__float__": "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")}
        if isinstance(o, complex | np.complexfloating):
            return {"__complex__": [self.encode(o.real, path), self.encode(o.imag, path)]}
        if isinstance(o, Path):
            return str(o)
        if isinstance(o, np.ndarray) or type(o).__module__.startswith("jax"):
            return self.array(o, path)
        if isinstance(o, dict):
            if all(isinstance(k, str) and not k.startswith("__") for k in o):
                return {k: self.encode(v, path + (k,)) for k, v in o.items()}
            return {"__items__": [[self.encode(k, path), self.encode(v, path + (str(k),))] for k, v in o.items()]}
        if isinstance(o, tuple) and not _is_namedtuple(o):
            return {"__tuple__": [self.encode(v, path + (i,)) for i, v in enumerate(o)]}
        if isinstance(o, list):
            return [self.encode(v, path + (i,)) for i, v in enumerate(o)]
        if _is_namedtuple(o) or dataclasses.is_dataclass(o):
            cls = type(o)
            if not cls.__module__.startswith("ehsjax"):
                raise ValueError(f"cannot save field {_dotted(path)!r}: {cls.__module__}.{cls.__qualname__} is not "
                                 "an ehsjax record")
            names = o._fields if _is_namedtuple(o) else [f.name for f in dataclasses.fields(o)]
            return {"__object__": f"{cls.__module__}:{cls.__qualname__}",
                    "fields": {n: self.encode(getattr(o, n), path + (n,)) for n in names}}
        raise ValueError(f"cannot save field {_dotted(path)!r} of type {type(o).__name__}")


def _is_namedtuple(o) -> bool:
    return isinstance(o, tuple) and isinstance(getattr(type(o), "_fields", None), tuple)


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(result)"


# ---- decoding --------------------------------------------------------------------------
class _Reader:
    def __init__(self, z, name: str):
        self.z = z
        self.name = name

    def decode(self, o):
        if isinstance(o, list):
            return [self.decode(v) for v in o]
        if not isinstance(o, dict):
            return o
        if "__array__" in o:
            key = o["__array__"]
            if key not in self.z.files:
                raise ValueError(f"{self.name!r} is damaged: its array {key!r} is missing")
            try:
                return self.z[key]
            except ValueError as e:  # an object array: it would need unpickling, which is never done
                raise ValueError(f"{self.name!r} is not a valid ehsjax result file: its array {key!r} cannot be "
                                 f"read without unpickling ({e}); ehsjax never unpickles") from None
        if "__float__" in o:
            return float(o["__float__"])
        if "__complex__" in o:
            re, im = (self.decode(v) for v in o["__complex__"])
            return complex(re, im)
        if "__tuple__" in o:
            return tuple(self.decode(v) for v in o["__tuple__"])
        if "__items__" in o:
            return {_hashable(self.decode(k)): self.decode(v) for k, v in o["__items__"]}
        if "__object__" in o:
            cls = _known_class(o["__object__"], self.name)
            fields = {k: self.decode(v) for k, v in o["fields"].items()}
            return _construct(cls, fields)
        return {k: self.decode(v) for k, v in o.items()}


def _hashable(k):
    return tuple(k) if isinstance(k, list) else k


def _known_class(ref: str, name: str):
    mod, _, qual = str(ref).partition(":")
    module = sys.modules.get(mod) if mod.split(".")[0] == "ehsjax" else None
    cls = module
    for part in qual.split("."):
        cls = getattr(cls, part, None) if cls is not None else None
    if not isinstance(cls, type):
        raise ValueError(f"{name!r} names a record {ref!r} that this version of ehsjax does not know")
    return cls


def _construct(cls, fields):
    if issubclass(cls, tuple):
        return cls(**fields)
    init = {f.name for f in dataclasses.fields(cls) if f.init}
    obj = cls(**{k: v for k, v in fields.items() if k in init})
    return obj


# ---- files -----------------------------------------------------------------------------
def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _check_save_path(path) -> Path:
    p = Path(path)
    if p.suffix != ".npz":
        raise ValueError(f"a result is saved as .npz; got path {str(path)!r}")
    if p.is_dir():
        raise ValueError(f"{str(path)!r} is an existing folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"the folder of {str(path)!r} does not exist")
    return p


def _write_npz(p: Path, arrays: dict) -> None:
    fd, tmp = tempfile.mkstemp(dir=str(p.parent if str(p.parent) else "."), prefix=f".{p.name}.", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _version() -> str:
    try:
        import importlib.metadata as md

        return md.version("ehsjax")
    except Exception:  # a source tree that is not installed
        return "unknown"


def result_arrays(result, extra: dict | None = None) -> dict:
    """The archive entries of `result` (its arrays and the `__ehsjax__` header), plus
    `extra` entries (other arrays a command keeps beside the result)."""
    w = _Writer(result._npz_key)
    fields = {f.name: w.encode(getattr(result, f.name), (f.name,)) for f in dataclasses.fields(result)}
    header = {"format": FORMAT, "version": FORMAT_VERSION, "kind": type(result).__name__,
              "ehsjax_version": _version(), "fields": fields}
    arrays = dict(extra or {})
    clash = sorted(set(arrays) & set(w.arrays))
    if clash:
        raise ValueError(f"extra entries {clash} clash with the result's own arrays")
    arrays.update(w.arrays)
    arrays[HEADER] = np.asarray(json.dumps(header, allow_nan=False))
    return arrays


def save_result(result, path, extra: dict | None = None) -> Path:
    p = _check_save_path(path)
    arrays = result_arrays(result, extra)  # encode everything before anything is written
    _write_npz(p, arrays)
    return p


def load(path):
    """Load a result written by `.save(path)` (any ehsjax result: `Simulation`,
    `SweepResult`, `TuneResult`, `MonteCarloResult`, `ScenarioCertificate`, ...).

    Never unpickles (`np.load(allow_pickle=False)`): a result file cannot run code.
    Raises ValueError naming the file for a missing file, a file that is not an
    ehsjax result, a truncated or damaged one, and one written in a newer format."""
    p = Path(path)
    name = str(path)
    if not p.is_file():
        raise ValueError(f"no result file {name!r}" + (" (it is a folder)" if p.is_dir() else ""))
    try:
        z = np.load(p, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise ValueError(f"{name!r} is not an ehsjax result file (not a readable .npz archive: it may be "
                         f"truncated or of another format): {e}") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ValueError(f"{name!r} is not an ehsjax result file (a single .npy array, not an .npz archive)")
    with z:
        if HEADER not in z.files:
            raise ValueError(f"{name!r} is not an ehsjax result file (an .npz archive without the {HEADER!r} "
                             "header; files written by `.save()` have it)")
        try:
            header = json.loads(str(z[HEADER]))
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
            raise ValueError(f"{name!r} is damaged or truncated: its header cannot be read ({e})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ValueError(f"{name!r} is not an ehsjax result file (header format {header.get('format')!r} "
                             f"if any, expected {FORMAT!r})" if isinstance(header, dict) else
                             f"{name!r} is not an ehsjax result file (its header is not a JSON object)")
        version = header.get("version")
        if not is_integer(version) or version < 1:
            raise ValueError(f"{name!r} has an invalid format version {version!r}")
        if version > FORMAT_VERSION:
            raise ValueError(f"{name!r} was written in result format {version} (by ehsjax "
                             f"{header.get('ehsjax_version', '?')}); this ehsjax reads formats up to "
                             f"{FORMAT_VERSION}: upgrade ehsjax to load it")
        kind = header.get("kind")
        if kind not in _KINDS:
            raise ValueError(f"{name!r} holds a result of kind {kind!r}, which this ehsjax does not know; "
                             f"known: {sorted(_KINDS)}")
        try:
            fields = _Reader(z, name).decode(header["fields"])
        except (zipfile.BadZipFile, EOFError, OSError, KeyError, TypeError, AttributeError) as e:
            raise ValueError(f"{name!r} is damaged or truncated: {type(e).__name__}: {e}") from None
    cls = _KINDS[kind]
    return cls(**fields)


# ---- the mixin ---------------------------------------------------------------------------
def _fmt(v) -> str:
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    return str(v)


def _unit_of(name: str, output_unit: str = "m", input_unit: str = "V") -> str:
    from ._metrics import metric_unit

    return metric_unit(name, output_unit, input_unit)


class Result:
    """Base of every ehsjax result: `save`, `summary`, `repr`, `plot`, `to_dataframe`."""

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        _KINDS[cls.__name__] = cls

    # -- files
    def _npz_key(self, path: tuple) -> str | None:
        """The archive entry name of the array at field `path` (None: the dotted path)."""
        fn = _view(self, 2)
        return fn(path) if fn is not None else None

    def save(self, path) -> Path:
        """Write this result to `path` (`.npz`: its arrays and strict JSON metadata,
        format version `FORMAT_VERSION`), atomically; `ehsjax.load(path)` reads it back
        with every field. Raises ValueError (nothing written) for a path that is not
        `.npz` or whose folder does not exist."""
        return save_result(self, path, _extra_entries(self))

    # -- reading
    def _summary_lines(self) -> list[str]:
        fn = _view(self, 0)
        return fn(self) if fn is not None else []

    def _units(self) -> tuple[str, str]:
        """`(output unit, input unit)` of the plant this result was computed on, where it is known."""
        meta = getattr(self, "meta", None) or {}
        if not isinstance(meta, dict):
            return "", ""
        units = meta.get("units")  # what the loops record: plant_units(plant)
        if isinstance(units, dict):
            return str(units.get("output", "")), str(units.get("input", ""))
        if _UNITERS:
            return _UNITERS[0](meta)
        return "", ""

    def summary(self) -> str:
        """A readable account of the result: its main values with units and how they were obtained."""
        lines = [type(self).__name__] + ["  " + line for line in self._summary_lines()]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.summary()

    def _repr_metrics(self, metrics: dict, indent: str = "") -> list[str]:
        out_u, in_u = self._units()
        lines = []
        for k, v in metrics.items():
            unit = _unit_of(k, out_u, in_u)
            lines.append(f"{indent}{k:28s} {_fmt(v)}{(' ' + unit) if unit else ''}")
        return lines

    # -- tables
    def _table(self) -> dict | None:
        fn = _view(self, 1)
        return fn(self) if fn is not None else None

    def to_dataframe(self):
        """The result's table as a `pandas.DataFrame` (pandas is optional: ValueError
        if it is not installed, or if this result has no table)."""
        table = self._table()
        if table is None:
            raise ValueError(f"a {type(self).__name__} has no table to turn into a DataFrame")
        try:
            import pandas as pd
        except ImportError:
            raise ValueError("to_dataframe() needs pandas, which is not installed (pip install pandas)") from None
        return pd.DataFrame(table)

    # -- figures
    def plot(self, **kwargs):
        """The result's first figure (matplotlib; returns the `Figure`). Keyword
        arguments depend on the result (see `ehsjax.plot`)."""
        fn = _PLOTTERS.get(type(self).__name__)
        if fn is None:
            raise ValueError(f"no figure is registered for a {type(self).__name__}")
        return fn(self, **kwargs)


# ---- what each kind shows (fields read by name; the classes live on higher floors) ---------
def _code_text(code) -> str:
    from ._results import RESULT_CODES

    return RESULT_CODES.get(int(code), f"code {int(code)}")


def _how(meta: dict) -> str:
    parts = []
    sol = meta.get("solver")
    if isinstance(sol, dict):
        parts.append(f"solver {sol.get('method', '?')}" + "".join(
            f", {k} {_fmt(sol[k])}" for k in ("rtol", "atol", "dt0") if sol.get(k) is not None))
    elif sol:
        parts.append(f"solver {sol}")
    if meta.get("t1") is not None:
        parts.append(f"t1 {_fmt(meta['t1'])} s")
    if meta.get("steady_window") is not None:
        parts.append(f"steady window {meta['steady_window']} s")
    if meta.get("metric_dt") is not None:
        parts.append(f"metrics every {_fmt(meta['metric_dt'])} s")
    return "; ".join(parts)


def _how_lines(meta) -> list[str]:
    how = _how(meta) if isinstance(meta, dict) else ""
    return [f"({how})"] if how else []


def _sim_lines(r) -> list[str]:
    m = r.meta
    lines = [f"{m.get('controller', '?')} on {m.get('plant', '?')}: {_code_text(r.result)} (result {int(r.result)})"]
    from ._metrics import METRIC_NAMES

    ordered = {k: r.metrics[k] for k in METRIC_NAMES if k in r.metrics}
    ordered.update({k: v for k, v in r.metrics.items() if k not in ordered})
    lines += r._repr_metrics(ordered)
    steps = r.stats.get("num_steps") if isinstance(r.stats, dict) else None
    how = _how(m)
    lines.append(f"({how}{'; ' if how else ''}{steps} solver steps)" if steps is not None else f"({how})")
    return lines


def _sampled_lines(r) -> list[str]:
    lines = _sim_lines(r)
    m = r.meta
    if m.get("Ts") is not None:
        lines.insert(1, f"sampled every Ts = {_fmt(m['Ts'])} s, noise {_fmt(m.get('noise', 0.0))}")
    return lines


def _sweep_lines(r) -> list[str]:
    ok = int(np.sum(np.asarray(r.result) == 0))
    m = r.meta
    lines = [f"{r.n} configurations of {m.get('controller', '?')!r} swept over {list(r.params)}: {ok} succeeded"]
    codes = sorted(set(np.asarray(r.result).tolist()) - {0})
    lines += [f"  {int(np.sum(np.asarray(r.result) == c))} x result {c}: {_code_text(c)}" for c in codes]
    if ok:
        out_u, in_u = r._units()
        best = r.best("rms_error_steady", 1)[0]
        gains = ", ".join(f"{k}={_fmt(best[k])}" for k in r.params)
        unit = _unit_of("rms_error_steady", out_u, in_u)
        lines.append(f"best by rms_error_steady: {gains}: {_fmt(best['rms_error_steady'])} {unit}")
    lines.append(f"({_how(m)})")
    return lines


def _sweep_table(r) -> dict:
    t = {k: np.asarray(v) for k, v in r.params.items()}
    t.update({k: np.asarray(v) for k, v in r.metrics.items()})
    t["result"] = np.asarray(r.result)
    t.update({f"margin_{k}": np.asarray(v) for k, v in r.margins.items()})
    if r.num_steps is not None:
        t["num_steps"] = np.asarray(r.num_steps)
    return t


def _sweep_key(path) -> str | None:
    # The names `ehsjax sweep` has always written (param_Kp, rms_error_steady, margin_*).
    if len(path) == 2 and path[0] == "params":
        return f"param_{path[1]}"
    if len(path) == 2 and path[0] == "metrics":
        return str(path[1])
    if len(path) == 2 and path[0] == "margins":
        return f"margin_{path[1]}"
    if len(path) == 1 and path[0] in ("result", "num_steps"):
        return path[0]
    return None


def _strict_meta(meta) -> np.ndarray:
    from ._json import json_ready

    clean, bad = json_ready(meta)
    if bad:
        clean["notes"] = f"non-finite values written as null: {', '.join(bad)}"
    return np.asarray(json.dumps(clean, allow_nan=False))


def _tune_lines(r) -> list[str]:
    hist = r.history
    cost = np.asarray(hist.get("cost")) if "cost" in hist else None
    lines = [f"tuned {r.names} over {len(cost) - 1 if cost is not None else '?'} steps from "
             f"{np.asarray(r.initial).shape[0]} start(s); best start {r.best_start}"]
    init = np.asarray(r.initial)[r.best_start]
    for j, n in enumerate(r.names):
        lines.append(f"  {n:12s} {_fmt(float(init[j]))} -> {_fmt(float(r.best_gains[n]))}")
    if cost is not None and cost.size:
        c = cost[:, r.best_start] if cost.ndim == 2 else cost
        finite = c[np.isfinite(c)]
        if finite.size:
            lines.append(f"cost (normalised, 1 = the first start's initial cost) {_fmt(c[0])} -> {_fmt(finite.min())}")
    lines += _how_lines(r.meta)
    return lines


def _history_table(hist: dict) -> dict:
    rows: dict[str, list] = {"iteration": [], "start": []}
    cols = {k: np.asarray(v) for k, v in hist.items() if np.asarray(v).ndim in (1, 2)}
    if not cols:
        return rows
    n_it = min(a.shape[0] for a in cols.values())
    n_st = max((a.shape[1] for a in cols.values() if a.ndim == 2), default=1)
    for k in cols:
        rows[k] = []
    for i in range(n_it):
        for s in range(n_st):
            rows["iteration"].append(i)
            rows["start"].append(s)
            for k, a in cols.items():
                rows[k].append(a[i, s] if a.ndim == 2 and s < a.shape[1] else (a[i] if a.ndim == 1 else np.nan))
    return rows


def _mc_lines(r) -> list[str]:
    t = r.table
    out_u, in_u = r._units()
    out_u = _unit_of("max_abs_error_steady", out_u, in_u)
    lines = [f"{t['samples']} plants drawn within +-{100 * r.spread:g}% (seed {r.seed}): {t['stable']} stable "
             f"({100 * t['fraction_stable']:.1f}%)"]
    qs = t.get("quantiles", [])
    for m in ("max_abs_error_steady", "rms_error_steady"):
        if m in t:
            vals = ", ".join(f"q{q:g}={_fmt(v) if v is not None else 'n/a'}" for q, v in zip(qs, t[m], strict=False))
            lines.append(f"{m} over the stable plants [{out_u}]: {vals}")
    lines += _how_lines(r.sweep.meta)
    return lines


def _mc_key(path) -> str | None:
    return _sweep_key(path[1:]) if path and path[0] == "sweep" else None


def _scenario_lines(r) -> list[str]:
    lines = [r.statement,
             f"{r.n_violations} of {r.n_samples} sampled plants violate the spec (epsilon {_fmt(r.epsilon)}, "
             f"beta {_fmt(r.beta)}; violation probability bound {_fmt(r.epsilon_bound)}); holds: {bool(r.holds)}",
             f"smallest margin {_fmt(float(np.min(r.smallest)))} (positive = holds); spec bounds {r.spec.bounds}"]
    lines += _how_lines(r.meta)
    return lines


def _scenario_table(r) -> dict:
    t = {k: np.asarray(v) for k, v in r.params.items()}
    t.update({f"margin_{k}": np.asarray(v) for k, v in r.margins.items()})
    t["smallest_margin"] = np.asarray(r.smallest)
    t.update({k: np.asarray(v) for k, v in r.metrics.items()})
    t["result"] = np.asarray(r.result)
    return t


def _falsify_lines(r) -> list[str]:
    w = r.worst or {}
    lines = [f"falsification over {r.names} (finds counterexamples, never proves their absence)",
             f"worst smallest margin found {_fmt(w.get('smallest_margin'))} (negative = spec violated) at "
             + ", ".join(f"{k}={_fmt(v)}" for k, v in (w.get("params") or {}).items())]
    c = r.comparison or {}
    if "gradient_worst_margin" in c:
        lines.append(f"gradient {_fmt(c['gradient_worst_margin'])} against random {_fmt(c.get('random_worst_margin'))}"
                     f" with {c.get('gradient_rollouts')} rollouts each")
    lines += _how_lines(r.meta)
    return lines


def _cert_lines(r) -> list[str]:
    lines = [f"all conditions hold: {bool(r.all_hold)}; Hurwitz: {bool(r.hurwitz)}",
             f"observer margin of (72): identity Q {_fmt(r.observer_margin_identity_Q)}, best Q "
             f"{_fmt(r.observer_margin_best_Q)}, ceiling {_fmt(r.observer_margin_upper_bound)} (positive = holds)",
             f"Gamma1 {_fmt(r.Gamma1)}, Gamma2 {_fmt(r.Gamma2)}, C {_fmt(r.C)}; T_c bound (70) "
             f"{_fmt(r.Tc_bound) if r.Tc_bound is not None else 'n/a'} s"]
    for c in r.conditions:
        if isinstance(c, dict):
            name = str(c.get("name", c.get("condition", "?"))) + (f" (step {c['k']})" if "k" in c else "")
            lines.append(f"  {str(name):30s} margin {_fmt(c.get('margin'))}  holds {c.get('holds')}")
    return lines


def _cert_table(r) -> dict | None:
    rows = [c for c in r.conditions if isinstance(c, dict)]
    if not rows:
        return None
    keys = [k for k in rows[0] if all(not isinstance(c.get(k), dict | list) for c in rows)]
    return {k: [c.get(k) for c in rows] for k in keys}


def _robust_lines(r) -> list[str]:
    lines = [f"robust tuning of {r.names} on {len(next(iter(r.train_params.values()), []))} training plants"]
    for n in r.names:
        lines.append(f"  {n:12s} {_fmt(r.initial.get(n))} -> {_fmt(r.final.get(n))}")
    cmp = r.comparison()
    if cmp is not None:
        a, b = cmp["initial"], cmp["tuned"]
        lines.append(f"fresh plants ({cmp['n_fresh_samples']}): worst smallest margin "
                     f"{_fmt(a['worst_smallest_margin'])}"
                     f" -> {_fmt(b['worst_smallest_margin'])}, violations {a['n_violations']} -> {b['n_violations']}")
    lines += _how_lines(r.meta)
    return lines


def _sim_table(r) -> dict:
    x = np.asarray(r.x)
    names = _state_names(r.meta, x.shape[1])
    t = {"t": np.asarray(r.t)}
    for j, n in enumerate(names):
        t[str(n)] = x[:, j]
    t["x1d"] = np.asarray(r.x1d)
    t["u"] = np.asarray(r.u)
    return t


def _sampled_table(r) -> dict:
    return {"t": np.asarray(r.t_metric), "error": np.asarray(r.error_metric), "u": np.asarray(r.u_metric)}


_VIEWS = {
    "Simulation": (_sim_lines, _sim_table, None),
    "SampledSimulation": (_sampled_lines, _sampled_table, None),
    "SweepResult": (_sweep_lines, _sweep_table, _sweep_key),
    "TuneResult": (_tune_lines, lambda r: _history_table(r.history), None),
    "MonteCarloResult": (_mc_lines, lambda r: _sweep_table(r.sweep), _mc_key),
    "ScenarioCertificate": (_scenario_lines, _scenario_table, None),
    "FalsificationResult": (_falsify_lines, lambda r: _history_table({k: v for k, v in r.history.items()
                                                                      if np.asarray(v).ndim <= 2}), None),
    "Certificate": (_cert_lines, _cert_table, None),
    "RobustTuneResult": (_robust_lines, lambda r: _history_table({k: v for k, v in r.history.items()
                                                                   if np.asarray(v).ndim <= 2}), None),
}


def _view(result, i):
    v = _VIEWS.get(type(result).__name__)
    return v[i] if v is not None else None


def _extra_entries(result) -> dict:
    # Entries kept for readers of the files `ehsjax sweep` and `ehsjax montecarlo` always wrote.
    kind = type(result).__name__
    if kind == "SweepResult":
        return {"meta": _strict_meta(result.meta)}
    if kind == "MonteCarloResult":
        meta = dict(result.sweep.meta)
        meta["montecarlo"] = {"spread": result.spread, "seed": result.seed, "table": result.table}
        return {"meta": _strict_meta(meta)}
    return {}
