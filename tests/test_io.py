"""Writing files (ehsjax/_app/_io.py): atomic writes with the umask and no temp file left
(also on SIGTERM), strict JSON with the non-finite values noted, the output-path checks."""

from __future__ import annotations

import json
import math
import os
import signal
import stat

import numpy as np
import pytest
from helpers import listing

from ehsjax._app import _io
from ehsjax._app._io import atomic_write, check_output_folder, check_output_path, json_ready, write_json


def test_atomic_write_uses_the_umask_and_leaves_no_temp(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write(tmp_path / "a.npz", lambda tmp: np.savez(open(tmp, "wb"), x=np.ones(3)), ".npz")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.npz").stat().st_mode) == 0o640
    assert listing(tmp_path) == ["a.npz"]

    def boom(tmp):
        open(tmp, "w").write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "b.json", boom, ".json")
    assert listing(tmp_path) == ["a.npz"]


def test_sigterm_during_a_write_removes_the_temp_file(tmp_path):
    before = signal.getsignal(signal.SIGTERM)

    def killed(tmp):
        open(tmp, "w").write("half")
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):  # the handler runs between bytecodes
            sum(range(100))
        raise AssertionError("SIGTERM was not delivered")

    with pytest.raises(SystemExit) as e:
        atomic_write(tmp_path / "s.npz", killed, ".npz")
    assert e.value.code == 128 + signal.SIGTERM
    assert listing(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) == before


def test_write_json_is_strict(tmp_path):
    doc = {"a": math.nan, "b": [1.0, math.inf, np.float64(-np.inf)], "c": {"d": np.array([1.0, np.nan])},
           "e": np.int64(3), "f": np.bool_(True), "g": np.float32(0.5), "notes": ["earlier"]}
    write_json(tmp_path / "x.json", doc)
    text = (tmp_path / "x.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    d = json.loads(text)
    assert d["a"] is None and d["b"] == [1.0, None, None] and d["c"]["d"] == [1.0, None]
    assert d["e"] == 3 and d["f"] is True and d["g"] == 0.5
    assert d["notes"][0] == "earlier" and "4 non-finite" in d["notes"][1]
    for key in ("a", "b[1]", "b[2]", "c.d[1]"):
        assert key in d["notes"][1]
    clean, bad = json_ready([math.nan])
    assert clean == [None] and bad == ["[0]"]


def test_check_output_helpers(tmp_path):
    (tmp_path / "f").write_text("x")
    assert check_output_path(tmp_path / "a.npz", ".npz") == tmp_path / "a.npz"
    assert check_output_folder(tmp_path / "new") == tmp_path / "new"
    assert not (tmp_path / "new").exists()
    with pytest.raises(ValueError, match="existing file"):
        check_output_folder(tmp_path / "f")
    with pytest.raises(ValueError, match="is a file"):
        check_output_path(tmp_path / "f" / "a.npz", ".npz")
    with pytest.raises(ValueError, match="does not exist"):
        _io.atomic_write(tmp_path / "no" / "a.json", lambda t: None, ".json")
