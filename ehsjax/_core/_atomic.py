"""Atomic file writes: a file is either the old one or the whole new one, never half-written
(not even on an exception, SIGTERM or Ctrl-C), with the permissions a plain `open` gives."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from pathlib import Path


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


def atomic_write(path: str | Path, write_fn, suffix: str) -> None:
    """Call `write_fn(tmp)` on a temporary file in `path`'s folder, then rename it to
    `path`: nothing half-written is ever left at `path`, and no temporary file is left
    behind (also on an exception, SIGTERM or Ctrl-C). The file gets the permissions a
    plain `open` would give (`0o666 & ~umask`), not mkstemp's 0600. A missing folder
    raises `ValueError` naming it."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise ValueError(f"output folder {str(folder)!r} does not exist")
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
