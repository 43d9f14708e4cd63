"""Writing outputs: paths checked before anything is computed; files written atomically
(`ehsjax._core._atomic`), JSON strictly (`ehsjax._core._json`), never half-written."""

from __future__ import annotations

import os
from pathlib import Path

from .._core._atomic import atomic_write
from .._core._json import json_ready, write_json

__all__ = ["CLIError", "atomic_write", "check_output_folder", "check_output_path", "json_ready", "write_figure",
           "write_json"]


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
    _check_parent(p, what)
    if p.exists() and not os.access(p, os.W_OK):
        raise CLIError(f"{what}: {str(path)!r} exists and is not writable")
    return p


def check_output_folder(path: str | Path, what: str = "--out") -> Path:
    """Refuse, before anything is computed, an output folder that cannot be used: an
    existing file, a missing or non-directory parent, an unwritable folder. The folder
    itself is not created here (create it only once every input is validated)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CLIError(f"{what} {str(path)!r} is an existing file, not a folder")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise CLIError(f"{what}: output folder {str(path)!r} is not writable")
        return p
    _check_parent(p, what, creating=str(path))
    return p


def _check_parent(p: Path, what: str, creating: str | None = None) -> None:
    parent = p.parent if str(p.parent) else Path(".")
    tail = f" (to create {creating!r} in)" if creating else ""
    if not parent.exists():
        # A parent under a file also lands here (`exists()` is False through a file).
        above = next((a for a in parent.parents if a.exists()), None)
        if above is not None and not above.is_dir():
            raise CLIError(f"{what}: {str(above)!r} is a file, not a folder")
        raise CLIError(f"{what}: output folder {str(parent)!r} does not exist{tail}")
    if not parent.is_dir():
        raise CLIError(f"{what}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CLIError(f"{what}: output folder {str(parent)!r} is not writable{tail}")


FIGURE_DPI = 110


def write_figure(path: str | Path, fig) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=FIGURE_DPI, format="png"), ".png")


def write_bytes(path: str | Path, data: bytes, suffix: str) -> None:
    """Write `data` to `path` atomically (nothing half-written is left there)."""
    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(data)

    atomic_write(path, write, suffix)
