"""Export a digital controller to a folder that runs outside Python.

[`export_controller`][ehsjax.export_controller] writes, into one new folder:

- `step.stablehlo`: `jax.export`'s serialized StableHLO of
  `flat_step(c, y, k) -> (u, c_next)` with every parameter inside (float64; `c` the
  state vector, `y` the measurement, `k` the int64 sample index);
- `<prefix>.h`, `<prefix>.c`: the same step as straight-line C99 generated from its
  jaxpr (`ehsjax._loop._cgen`), state and parameters as static arrays, no runtime:
  `cc -std=c99 -O2 main.c <prefix>.c -lm` is all a C program needs;
- `manifest.json`: inputs and outputs (names, shapes, dtypes, units), `Ts`, the
  design (`DigitalController.describe()`: controller, gains, plant model and
  parameters, method, delay, limits), the initial state `c_0`, the package and JAX
  versions, and the SHA-256 of every file.

The folder is built next to its destination and renamed into place, so a failed
export leaves nothing behind (an existing export at the path is replaced only
once the new one is complete). [`load_controller`][ehsjax.load_controller] reads it
back (refusing an artefact written by another ehsjax version) as an object with
`init()` and `step(c, y, k)`.

Why both: the StableHLO is the exact XLA program (to run under any StableHLO
consumer; an IREE compile for the CPU needs `--iree-input-demote-f64-to-f32=false`
and `--iree-llvmcpu-link-embedded=false`, and a C caller then needs the IREE
runtime built from source); the C source needs nothing but a C compiler.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._core._json import json_text
from ._cgen import c_source

FORMAT = "ehsjax-digital-controller/1"


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("ehsjax")
    except metadata.PackageNotFoundError:
        return "0.0.0+unknown"


def _check_dest(path) -> Path:
    if not isinstance(path, str | os.PathLike) or str(path) == "":
        raise ValueError(f"export path must be a folder path; got path={path!r}")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"export path {str(p)!r} exists and is not a folder")
    if p.is_dir() and any(p.iterdir()) and not (p / "manifest.json").is_file():
        raise ValueError(f"export path {str(p)!r} is a non-empty folder that is not an ehsjax export; refusing to "
                         "replace it")
    parent = p.resolve().parent
    if not parent.is_dir():
        raise ValueError(f"export path {str(p)!r}: the parent folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"export path {str(p)!r}: the parent folder {str(parent)!r} is not writable")
    return p


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def export_controller(digital, path, *, prefix: str = "ehsjax_ctrl") -> dict:
    """Write the artefact folder for a [`DigitalController`][ehsjax.DigitalController]
    (see the module documentation); returns the manifest.

    The path is checked before anything is computed: a file, a non-empty folder
    that is not an earlier export, or a parent that does not exist or is not
    writable is refused with the path named.
    """
    dest = _check_dest(path)
    if not isinstance(prefix, str) or not prefix.isidentifier():
        raise ValueError(f"C prefix must be a C identifier; got prefix={prefix!r}")
    c0 = np.asarray(digital.ravel_state(digital.init()), np.float64)
    y_shape = () if digital.output_only else (digital.n_inputs,)
    header, source = c_source(digital, prefix)
    files = {"step.stablehlo": _stablehlo(digital, c0, y_shape), f"{prefix}.h": header.encode(),
             f"{prefix}.c": source.encode()}
    manifest = _manifest(digital, prefix, c0, y_shape, files)
    files["manifest.json"] = (json_text(manifest) + "\n").encode()
    _write_folder(dest, files)
    return manifest


def _stablehlo(digital, c0, y_shape) -> bytes:
    """`jax.export`'s serialized StableHLO of the step `(c, y, k) -> (u, c_next)`."""
    specs = (jax.ShapeDtypeStruct(c0.shape, jnp.float64), jax.ShapeDtypeStruct(y_shape, jnp.float64),
             jax.ShapeDtypeStruct((), jnp.int64))
    exp = jax.export.export(jax.jit(lambda c, y, k: digital.flat_step(c, y, k)))(*specs)
    return bytes(exp.serialize())


def _manifest(digital, prefix: str, c0, y_shape, files: dict) -> dict:
    """What the artefact holds: inputs, outputs and units, Ts, the design, the C API, hashes."""
    plant, up = digital.plant, prefix.upper()
    y_unit = plant.output_unit() if digital.output_only else list(plant.state_units())
    return {
        "format": FORMAT, "ehsjax_version": _version(), "jax_version": jax.__version__,
        "Ts_s": float(digital.Ts),
        "inputs": [
            {"name": "c", "shape": list(c0.shape), "dtype": "float64", "meaning": "controller state vector c_k"},
            {"name": "y", "shape": list(y_shape), "dtype": "float64", "unit": y_unit,
             "meaning": "measured output y(t_k)" if digital.output_only else "measured physical state x(t_k)"},
            {"name": "k", "shape": [], "dtype": "int64", "meaning": "sample index, t_k = k Ts"},
        ],
        "outputs": [
            {"name": "u", "shape": [], "dtype": "float64", "unit": plant.input_unit(),
             "meaning": f"control input u_k ({plant.input_name()})" + (
                 ", applied at t_{k+1} (one-sample delay)" if digital.delay else ", applied at t_k")},
            {"name": "c_next", "shape": list(c0.shape), "dtype": "float64", "meaning": "controller state c_{k+1}"},
        ],
        "initial_state": [float(v) for v in c0],
        "design": digital.describe(),
        "c_api": {"header": f"{prefix}.h", "source": f"{prefix}.c",
                  "init": f"void {prefix}_init(double c[{up}_NX])",
                  "step": f"double {prefix}_step(double c[{up}_NX], const double y[{up}_NY], int64_t k)",
                  "compile": f"cc -std=c99 -O2 your_main.c {prefix}.c -lm"},
        "sha256": {name: _sha(data) for name, data in files.items()},
    }


def _write_folder(dest: Path, files: dict) -> None:
    """All files into a temporary sibling folder, then one rename onto `dest` (an earlier
    export there is replaced whole): never a half-written artefact."""
    parent = dest.resolve().parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".partial", dir=parent))
    try:
        for name, data in files.items():
            with open(tmp / name, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, 0o777 & ~_umask())
        old = None
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.replace(dest, old)
        os.replace(tmp, dest)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


class LoadedController:
    """An exported controller read back: `init() -> c_0` (float64 vector) and
    `step(c, y, k) -> (u, c_next)` running the deserialized StableHLO."""

    def __init__(self, manifest, exported):
        self.manifest = manifest
        self._exp = exported
        self.Ts = float(manifest["Ts_s"])

    def init(self):
        return jnp.asarray(self.manifest["initial_state"], jnp.float64)

    def step(self, c, y, k):
        return self._exp.call(jnp.asarray(c, jnp.float64), jnp.asarray(y, jnp.float64), jnp.asarray(k, jnp.int64))


def load_controller(path) -> LoadedController:
    """Read an export folder; refuses a missing or altered file and an artefact
    written by a different ehsjax version (both versions named)."""
    p = Path(path)
    mpath = p / "manifest.json"
    if not mpath.is_file():
        raise ValueError(f"no ehsjax export at {str(p)!r} (manifest.json missing)")
    manifest = json.loads(mpath.read_text())
    if manifest.get("format") != FORMAT:
        raise ValueError(f"{str(mpath)!r} is not an ehsjax digital-controller manifest (format "
                         f"{manifest.get('format')!r}, expected {FORMAT!r})")
    if manifest.get("ehsjax_version") != _version():
        raise ValueError(f"the export at {str(p)!r} was written by ehsjax {manifest.get('ehsjax_version')!r}; this is "
                         f"ehsjax {_version()!r}: export it again with this version")
    blob = (p / "step.stablehlo").read_bytes()
    if _sha(blob) != manifest["sha256"]["step.stablehlo"]:
        raise ValueError(f"{str(p / 'step.stablehlo')!r} does not match the manifest's SHA-256 (altered or partial)")
    return LoadedController(manifest, jax.export.deserialize(bytearray(blob)))
