"""Writing outputs: atomically, with the umask's permissions, never half-written."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


class CLIError(ValueError):
    """Bad input: reported on stderr with exit code 2."""


def check_output_path(path: str | Path, ext: str, what: str = "--out") -> Path:
    """Refuse, before anything is computed, an output path that cannot be written:
    wrong extension, an existing directory, a missing or non-directory parent, or a
    folder without write permission."""
    p = Path(path)
    if not str(p).endswith(ext):
        raise CLIError(f"{what} must end in {ext}; got {str(path)!r}")
    if p.is_dir():
        raise CLIError(f"{what} {str(path)!r} is an existing directory, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise CLIError(f"{what}: output folder {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise CLIError(f"{what}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CLIError(f"{what}: output folder {str(parent)!r} is not writable")
    return p


def atomic_write(path: str | Path, write_fn, suffix: str):
    """Write through a temporary file in the same folder, then rename: nothing
    half-written is ever left at `path`."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise CLIError(f"output folder {str(path.parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(dir=str(path.parent or "."), suffix=suffix)
    os.close(fd)
    try:
        write_fn(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path: str | Path, doc) -> None:
    """`doc` as indented JSON, atomically."""

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(json.dumps(doc, indent=2, default=_json_default))

    atomic_write(path, write, ".json")


def write_figure(path: str | Path, fig) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")


def _json_default(o):
    if isinstance(o, float | np.floating):
        return float(o)
    return str(o)
