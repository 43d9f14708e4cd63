"""Writing outputs: checked before anything is computed, written atomically with the
umask's permissions, never half-written (not even on SIGTERM or Ctrl-C)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
import threading
from pathlib import Path

from .._core._json import json_ready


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


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _Terminated(SystemExit):
    """Raised by the temporary SIGTERM handler of `atomic_write` (exit status 143 = 128 + 15)."""


@contextlib.contextmanager
def _signals_raise():
    """While writing, SIGTERM raises (like Ctrl-C raises KeyboardInterrupt) so that the
    `finally` of `atomic_write` removes the temporary file; the previous handlers are
    restored afterwards. Signal handlers can only be set from the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise _Terminated(128 + signum)

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        current = signal.getsignal(sig)
        # An ignored signal stays ignored; Python's own SIGINT handler already raises.
        if current in (signal.SIG_IGN, signal.default_int_handler):
            continue
        try:
            previous[sig] = signal.signal(sig, handler)
        except (ValueError, OSError):  # pragma: no cover - not settable here
            pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def atomic_write(path: str | Path, write_fn, suffix: str):
    """Write through a temporary file in the same folder, then rename: nothing
    half-written is ever left at `path`, and no temporary file is left behind (also
    on an exception, SIGTERM or Ctrl-C). The file gets the permissions a plain
    `open` would give (`0o666 & ~umask`), not mkstemp's 0600."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise CLIError(f"output folder {str(folder)!r} does not exist")
    with _signals_raise():
        fd, tmp = tempfile.mkstemp(dir=str(folder), prefix=f".{path.name}.", suffix=suffix)
        os.close(fd)
        try:
            write_fn(tmp)
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)


# ---- strict JSON ---------------------------------------------------------------------
def _note(bad: list[str]) -> str:
    shown = ", ".join(bad[:20]) + (f" and {len(bad) - 20} more" if len(bad) > 20 else "")
    return f"{len(bad)} non-finite value(s) (not a number or infinite) written as null: {shown}"


def write_json(path: str | Path, doc) -> None:
    """`doc` as indented, strict JSON (no NaN/Infinity: such values become null and a
    `notes` entry of the document says which keys they were), atomically."""
    clean, bad = json_ready(doc)
    if bad and isinstance(clean, dict):
        notes = clean.get("notes")
        notes = list(notes) if isinstance(notes, list) else ([] if notes is None else [notes])
        clean["notes"] = notes + [_note(bad)]
    text = json.dumps(clean, indent=2, allow_nan=False)

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write, ".json")


def write_figure(path: str | Path, fig) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), ".png")
