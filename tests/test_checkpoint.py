"""Checkpoints of a chunked sweep (ehsjax/_batch/_checkpoint.py): an interrupted sweep
resumes from its finished chunks to the same final file, other settings are refused, a
truncated or damaged chunk is recomputed, a folder that cannot be created is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ehsjax as ej
from ehsjax._app._cli import main

ARGS = ["sweep", "--controller", "pid", "--param", "Kp=300:600:3", "--param", "Ki=5000:15000:2", "--t1", "0.3",
        "--chunk-size", "2"]
ARGS_SHORT = ["sweep", "--controller", "pid", "--param", "Kp=300:600:2", "--param", "Ki=5000:15000:2", "--t1",
              "0.1", "--chunk-size", "2"]


def _load(path):
    z = np.load(path)
    return {k: z[k] for k in z.files if k not in ("meta", "__ehsjax__")}  # both hold wall times


def test_interrupted_sweep_resumes_to_the_same_answer(tmp_path, monkeypatch):
    full = tmp_path / "full.npz"
    assert main(ARGS + ["--out", str(full)]) == 0
    assert not (tmp_path / "full.npz.chunks").exists()  # removed once the final file is written

    # interrupt a second run after its second chunk
    from ehsjax._batch import _checkpoint

    out = tmp_path / "run.npz"
    saved = []
    real_save = _checkpoint.Checkpoint.save

    def save_then_stop(self, i, o):
        real_save(self, i, o)
        saved.append(i)
        if len(saved) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(_checkpoint.Checkpoint, "save", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        main(ARGS + ["--out", str(out)])
    monkeypatch.setattr(_checkpoint.Checkpoint, "save", real_save)
    assert not out.exists()
    chunks = tmp_path / "run.npz.chunks"
    assert sorted(p.name for p in chunks.glob("chunk_*.npz")) == ["chunk_00000.npz", "chunk_00001.npz"]

    # without --resume the leftover is refused, naming the folder; nothing is computed
    assert main(ARGS + ["--out", str(out)]) == 2
    # with --resume only the missing chunk runs
    computed = []
    from ehsjax._batch import _sweep

    real_one = _sweep._run_one_chunk

    def counting(*a, **k):
        computed.append(1)
        return real_one(*a, **k)

    monkeypatch.setattr(_sweep, "_run_one_chunk", counting)
    assert main(ARGS + ["--resume", "--out", str(out)]) == 0
    assert len(computed) == 1
    assert not chunks.exists()
    a, b = _load(full), _load(out)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_resume_refuses_other_settings(tmp_path):
    plant = ej.ehs_preset("paper")
    c = ej.make_controller("pid", plant)
    params = {"Kp": np.array([300.0, 400.0, 500.0])}
    ej.sweep(plant, c, params, t1=0.2, chunk_size=2, checkpoint=tmp_path / "ck")
    with pytest.raises(ValueError, match="other configurations or settings"):
        ej.sweep(plant, c, {"Kp": np.array([300.0, 400.0, 501.0])}, t1=0.2, chunk_size=2,
                 checkpoint=tmp_path / "ck", resume=True)


@pytest.mark.slow
def test_resume_recomputes_a_truncated_or_damaged_chunk(tmp_path, monkeypatch, capsys):
    from ehsjax._app._cli import main
    from ehsjax._batch import _checkpoint

    full = tmp_path / "full.npz"
    assert main(ARGS_SHORT + ["--out", str(full)]) == 0
    out = tmp_path / "run.npz"
    real_save = _checkpoint.Checkpoint.save

    def save_then_stop(self, i, o):
        real_save(self, i, o)
        if i == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(_checkpoint.Checkpoint, "save", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        main(ARGS_SHORT + ["--out", str(out)])
    monkeypatch.setattr(_checkpoint.Checkpoint, "save", real_save)
    chunks = tmp_path / "run.npz.chunks"
    c0, c1 = chunks / "chunk_00000.npz", chunks / "chunk_00001.npz"
    c0.write_bytes(c0.read_bytes()[:100])  # truncated
    c1.write_bytes(b"not a zip at all")  # damaged
    assert main(ARGS_SHORT + ["--resume", "--out", str(out)]) == 0
    a, b = np.load(full), np.load(out)
    for k in ("rms_error_steady", "settling_time", "result"):
        np.testing.assert_array_equal(a[k], b[k])
    rec = json.loads(str(b["meta"]))["checkpoint_chunks_recomputed"]
    assert len(rec) == 2 and "chunk_00000.npz" in rec[0] and "chunk_00001.npz" in rec[1]


def test_a_checkpoint_folder_that_cannot_be_created_is_refused_before_computing(tmp_path, capsys):
    from ehsjax._app._cli import main

    long = tmp_path / ("a" * 250 + ".npz")  # the file's name fits; OUT.chunks is too long
    assert main(ARGS_SHORT + ["--out", str(long)]) == 2
    err = capsys.readouterr().err
    assert "checkpoint folder" in err and "cannot be" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())
    with pytest.raises(ValueError, match="does not exist"):
        ej.sweep(ej.ehs_preset("paper"), ej.PID(), {"Kp": [300.0]}, t1=0.1, checkpoint=tmp_path / "no" / "ck")
