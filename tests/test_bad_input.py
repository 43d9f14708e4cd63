"""Nothing lost, nothing half-done: every bad input is refused before anything is
computed (exit code 2, a message naming the value), and no output file or folder is
left behind. The compute functions are replaced by tripwires, so a test that got as far
as computing fails at once instead of running."""

from __future__ import annotations

import json
import math
import os

import pytest
from helpers import listing, refused, write_file

import ehsjax as ej
from ehsjax._app import _io
from ehsjax._app._cli import _montecarlo, _reproduce, _simulate, _sweep, _tune, main
from ehsjax._batch._params import grid, parse_range, random_samples
from ehsjax._batch._tune import tune
from ehsjax._core._reference import SineSumReference, check_reference
from ehsjax.app import run_reproduce

ROOT = os.geteuid() == 0  # root ignores file permissions: the "unwritable" cases cannot be made


class Computed(AssertionError):
    pass


@pytest.fixture(autouse=True)
def tripwires(monkeypatch):
    """Any command that reaches its computation fails the test (validation comes first)."""

    def trip(*a, **k):
        raise Computed("computation started before the input was refused")

    monkeypatch.setattr(_simulate, "simulate", trip)
    monkeypatch.setattr(_sweep, "sweep", trip)
    monkeypatch.setattr(_montecarlo, "montecarlo", trip)
    monkeypatch.setattr(_tune, "tune", trip)
    monkeypatch.setattr(_reproduce, "run_reproduce", trip)


# ---- output paths: checked first ---------------------------------------------------------
def _out_cases(tmp_path, ext):
    (tmp_path / f"adir{ext}").mkdir()
    (tmp_path / "afile").write_text("x")
    return [
        (str(tmp_path / "missing" / f"o{ext}"), "does not exist"),
        (str(tmp_path / f"adir{ext}"), "existing directory"),
        (str(tmp_path / "afile" / f"o{ext}"), "is a file"),
        (str(tmp_path / "afile" / "deeper" / f"o{ext}"), "is a file"),
        (str(tmp_path / "o.txt"), ext),
    ]


@pytest.mark.parametrize("command, extra", [
    ("simulate", ["--controller", "pid", "--t1", "0.2"]),
    ("sweep", ["--controller", "pid", "--param", "Kp=400:600:2", "--t1", "0.2"]),
    ("montecarlo", ["--controller", "pid", "--samples", "2", "--t1", "0.2"]),
])
def test_bad_out_paths_refused_before_computing(tmp_path, capsys, command, extra):
    for out, word in _out_cases(tmp_path, ".npz"):
        before = listing(tmp_path)
        refused(capsys, [command, *extra, "--out", out], "--out", word)
        assert listing(tmp_path) == before


def test_tune_out_and_plot_paths(tmp_path, capsys):
    for out, word in _out_cases(tmp_path, ".json"):
        refused(capsys, ["tune", "--controller", "pid", "--params", "Kp", "--out", out], "--out", word)
    refused(capsys, ["tune", "--controller", "pid", "--params", "Kp", "--out", str(tmp_path / "t.json"),
                      "--plot", str(tmp_path / "nope" / "t.png")], "--plot", "does not exist")
    assert not (tmp_path / "t.json").exists()


@pytest.mark.skipif(ROOT, reason="root can write into a read-only folder")
def test_unwritable_folderrefused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        refused(capsys, ["simulate", "--controller", "pid", "--out", str(ro / "x.npz")], "not writable")
        refused(capsys, ["reproduce", "--out", str(ro / "rep")], "not writable")
    finally:
        ro.chmod(0o700)
    assert list(ro.iterdir()) == []


@pytest.mark.parametrize("command, args, flag", [
    ("sweep", ["--controller", "pid", "--param", "Kp=400:600:2", "--plot", "{missing}/s.png"], "--plot"),
    ("montecarlo", ["--controller", "pid", "--samples", "2", "--plot", "{missing}/m.png"], "--plot"),
    ("montecarlo", ["--controller", "pid", "--samples", "2", "--json", "{missing}/m.json"], "--json"),
    ("montecarlo", ["--controller", "pid", "--samples", "2", "--plot", "{tmp}/m.txt"], "--plot"),
    ("montecarlo", ["--controller", "pid", "--samples", "2", "--json", "{tmp}/m.txt"], "--json"),
])
def test_side_outputs_checked_before_the_npz_is_written(tmp_path, capsys, command, args, flag):
    out = tmp_path / "o.npz"
    args = [a.format(missing=tmp_path / "missing", tmp=tmp_path) for a in args]
    refused(capsys, [command, *args, "--t1", "0.2", "--out", str(out)], flag)
    assert listing(tmp_path) == []


# ---- reproduce: --out is a folder, created only after validation --------------------------
def test_reproduce_out_folder(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    refused(capsys, ["reproduce", "--out", str(tmp_path / "afile")], "afile", "existing file")
    refused(capsys, ["reproduce", "--out", str(tmp_path / "a" / "b")], "does not exist")
    refused(capsys, ["reproduce", "--out", str(tmp_path / "afile" / "b")], "is a file")
    refused(capsys, ["reproduce", "--out", str(tmp_path / "r"), "--runs-at-once", "0"], "--runs-at-once", "got 0")
    assert listing(tmp_path) == ["afile"]


@pytest.mark.parametrize("flag, content, words", [
    ("--gains", '{"zzz_gain": 1.0}', ["zzz_gain"]),
    ("--gains", b"\x00\x9f\xff binary", ["is not a text", "g.json"]),
    ("--gains", '{"gamma2": -1}', ["gamma2", "-1"]),
    ("--gains", '[1, 2]', ["JSON object"]),
    ("--plant", '{"Ps": 1e5}', ["Ps", "Pt"]),
    ("--reference", '{"offset": 0.45, "sines": [{"amplitude": 0.2, "frequency_hz": 0.5}]}', ["range", "0.65"]),
])
def test_reproduce_bad_inputs_create_nothing(tmp_path, capsys, flag, content, words):
    path = write_file(tmp_path, "g.json", content)
    out = tmp_path / "rep"
    refused(capsys, ["reproduce", "--out", str(out), "--t1", "0.1", flag, path], *words)
    assert not out.exists()


def test_reproduce_missing_files_are_named(tmp_path, capsys):
    out = tmp_path / "rep"
    for flag in ("--reference", "--gains", "--plant"):
        missing = str(tmp_path / f"missing{flag[2:]}.json")
        refused(capsys, ["reproduce", "--out", str(out), flag, missing], missing, "does not exist")
    folder = tmp_path / "afolder.json"
    folder.mkdir()
    refused(capsys, ["reproduce", "--out", str(out), "--gains", str(folder)], "afolder.json", "folder")
    assert not out.exists()


def test_run_reproduce_validates_before_creating_the_folder(tmp_path):
    out = tmp_path / "rep"
    with pytest.raises(ValueError, match="zzz"):
        run_reproduce(out, t1=0.1, gains={"zzz": 1.0})
    with pytest.raises(ValueError, match="range"):
        run_reproduce(out, t1=0.1, reference=SineSumReference(0.6, [0.1], [1.0]))
    with pytest.raises(ValueError, match="does not exist"):
        run_reproduce(tmp_path / "a" / "b", t1=0.1)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match=f"concurrency.*{bad!r}"):
            run_reproduce(out, t1=0.1, concurrency=bad)
    assert listing(tmp_path) == []


# ---- sizes: memory and time before anything is allocated ---------------------------------
@pytest.mark.parametrize("argv", [
    ["simulate", "--controller", "pid", "--t1", "1e9", "--out", "{tmp}/s.npz"],
    ["sweep", "--controller", "pid", "--param", "Kp=400:600:2", "--t1", "1e9", "--out", "{tmp}/s.npz"],
    ["montecarlo", "--controller", "pid", "--samples", "2", "--t1", "1e9", "--out", "{tmp}/m.npz"],
    ["tune", "--controller", "pid", "--params", "Kp", "--t1", "1e9", "--out", "{tmp}/t.json"],
    ["reproduce", "--t1", "1e9", "--out", "{tmp}/rep"],
])
def test_absurd_horizon_refused_with_the_memory_it_needs(tmp_path, capsys, argv):
    argv = [a.format(tmp=tmp_path) for a in argv]
    err = refused(capsys, argv, "--t1", "1e+09", "TiB", "2 GiB")
    assert "shorten --t1" in err
    assert listing(tmp_path) == []


def test_one_huge_sweep_axis_refused_before_allocating(tmp_path, capsys):
    refused(capsys, ["sweep", "--controller", "pid", "--param", "Kp=1:2:1000000000", "--out",
                      str(tmp_path / "s.npz")], "Kp", "1000000000", "limit")
    with pytest.raises(ValueError, match="limit"):
        parse_range("Kp=1:2:1000000000")
    with pytest.raises(ValueError, match="1000000000"):  # no 8 GB linspace first
        grid({"Kp": (1.0, 2.0, 10**9)})
    with pytest.raises(ValueError, match="limit"):
        grid({"a": (1.0, 2.0, 10**5), "b": (1.0, 2.0, 10**5), "c": (1.0, 2.0, 10**5)})
    with pytest.raises(ValueError, match="seed"):
        random_samples({"a": (1.0, 2.0)}, 3, seed=-1)
    assert listing(tmp_path) == []


def test_long_batched_runs_need_yes_and_say_how_long(tmp_path, capsys):
    out = str(tmp_path / "s.npz")
    err = refused(capsys, ["sweep", "--controller", "pid", "--param", "Kp=400:600:10000", "--param",
                            "Ki=1e3:1e4:1000", "--out", out], "--yes", "days", "10000000 configurations",
                   "per configuration per simulated second")
    assert "10-minute" in err
    refused(capsys, ["montecarlo", "--controller", "proposed-revised", "--samples", "100000", "--out", out],
             "--yes", "100000 configurations")
    # With --yes it goes on (to the tripwire): the expected time is printed first.
    with pytest.raises(Computed):
        main(["sweep", "--controller", "pid", "--param", "Kp=400:600:1000", "--yes", "--out", out])
    assert "expected time about" in capsys.readouterr().out
    assert listing(tmp_path) == []


def test_small_runs_print_the_expected_time(tmp_path, capsys):
    with pytest.raises(Computed):
        main(["montecarlo", "--controller", "pid", "--samples", "4", "--t1", "0.5", "--out", str(tmp_path / "m.npz")])
    assert "expected time about" in capsys.readouterr().out


# ---- numbers in range ----------------------------------------------------------------------
@pytest.mark.parametrize("extra, words", [
    (["--lr", "nan"], ["--lr", "nan"]),
    (["--lr", "-0.1"], ["--lr", "-0.1"]),
    (["--lr", "0"], ["--lr", "0.0"]),
    (["--lr", "inf"], ["--lr", "inf"]),
    (["--steps", "0"], ["--steps", "0"]),
    (["--starts", "-2"], ["--starts", "-2"]),
    (["--seed", "-1"], ["--seed", "-1"]),
    (["--w-margin", "nan"], ["--w-margin"]),
    (["--params", "zzz"], ["gain to tune", "zzz"]),
    (["--params", "Kp,m"], ["plant parameter", "m"]),
    (["--params", ""], ["--params"]),
    (["--gradient", "adjoint", "--adjoint-dt", "0"], ["--adjoint-dt", "0.0"]),
    (["--gradient", "adjoint", "--adjoint-dt", "nan"], ["--adjoint-dt", "nan"]),
    (["--adjoint-dt", "0"], ["--adjoint-dt", "0.0"]),
    (["--gradient", "reverse", "--adjoint-dt", "1e-4"], ["--adjoint-dt", "--gradient reverse"]),
])
def test_tune_bad_numbers_and_names(tmp_path, capsys, extra, words):
    out = tmp_path / "t.json"
    argv = ["tune", "--controller", "pid", "--params", "Kp", "--t1", "0.2", "--out", str(out)]
    refused(capsys, argv + extra, *words)
    assert not out.exists()


def test_tune_library_refuses_bad_numbers():
    plant = ej.ehs_preset("paper")
    for kw, word in [({"learning_rate": math.nan}, "learning_rate"), ({"learning_rate": -1.0}, "learning_rate"),
                     ({"learning_rate": 0.0}, "learning_rate"), ({"steps": 0}, "steps"), ({"steps": 2.5}, "steps"),
                     ({"starts": 0}, "starts"), ({"spread": math.nan}, "spread"), ({"spread": 1.0}, "spread"),
                     ({"seed": -1}, "seed"), ({"steps": True}, "steps"), ({"adjoint": "adjoint"}, "adjoint="),
                     ({"adjoint": 1e-4}, "adjoint=")]:
        with pytest.raises(ValueError, match=word):
            tune(plant, ej.PID(), ["Kp"], t1=0.1, **kw)
    with pytest.raises(ValueError, match="gain to tune"):
        tune(plant, ej.PID(), ["zzz"], t1=0.1)


@pytest.mark.parametrize("command, extra, words", [
    ("sweep", ["--param", "Kp=400:600:2", "--seed", "-1"], ["--seed", "-1"]),
    ("sweep", ["--param", "Kp=400:600:2", "--random", "0"], ["--random", "0"]),
    ("sweep", ["--param", "Kp=400:600:2", "--chunk-size", "0"], ["--chunk-size", "0"]),
    ("sweep", ["--param", "Kp=400:600:2", "--top", "0"], ["--top", "0"]),
    ("sweep", ["--param", "zzz=1:2:2"], ["zzz"]),
    ("sweep", ["--param", "Ps=1e4:2e7:2"], ["Ps", "10000", "Pt"]),
    ("sweep", ["--param", "Kp=1:2:2", "--param", "Kp=1:2:2"], ["twice"]),
    ("sweep", ["--param", "Kp=0:2:2", "--log"], ["--log", "Kp"]),
    ("montecarlo", ["--samples", "2", "--seed", "-1"], ["--seed", "-1"]),
    ("montecarlo", ["--samples", "0"], ["--samples", "0"]),
    ("montecarlo", ["--samples", "2", "--spread", "1.5"], ["--spread", "1.5"]),
    ("montecarlo", ["--samples", "2", "--spread", "nan"], ["--spread", "nan"]),
    ("montecarlo", ["--samples", "2", "--params", "m,mass"], ["mass"]),
    ("montecarlo", ["--samples", "2", "--chunk-size", "-3"], ["--chunk-size", "-3"]),
    ("simulate", ["--t1", "nan"], ["t1", "nan"]),
    ("simulate", ["--t1", "inf"], ["t1", "inf"]),
])
def test_batch_bad_numbers_and_names(tmp_path, capsys, command, extra, words):
    out = tmp_path / "o.npz"
    refused(capsys, [command, "--controller", "pid", "--t1", "0.2", *extra, "--out", str(out)], *words)
    assert listing(tmp_path) == []


def test_sweep_gain_out_of_range_names_the_gain(tmp_path, capsys):
    refused(capsys, ["sweep", "--controller", "proposed-revised", "--param", "gamma2=-1:2:2", "--t1", "0.2",
                      "--out", str(tmp_path / "s.npz")], "gamma2", "-1")


# ---- inputs that do not name the culprit ---------------------------------------------------
@pytest.mark.parametrize("controller, gains, words", [
    ("proposed-revised", '{"gamma2": -1}', ["gamma2", "-1", "proposed-revised"]),
    ("proposed-revised", '{"kappa9": 1}', ["kappa9", "proposed-revised"]),
    ("proposed", '{"delta": 0}', ["delta", "0", "'proposed'"]),
    ("pid", '{"Kp": "big"}', ["Kp", "big"]),
    ("pid", '{"Kp": NaN}', ["Kp", "nan"]),
])
def test_gain_errors_name_gain_value_and_controller(tmp_path, capsys, controller, gains, words):
    g = write_file(tmp_path, "g.json", gains)
    out = tmp_path / "o.npz"
    refused(capsys, ["simulate", "--controller", controller, "--gains", g, "--out", str(out)], *words)
    assert not out.exists()


def test_binary_and_folder_input_files_are_named(tmp_path, capsys):
    out = tmp_path / "o.npz"
    b = write_file(tmp_path, "bin.json", bytes(range(256)))
    for flag in ("--gains", "--plant", "--reference"):
        refused(capsys, ["simulate", "--controller", "pid", flag, b, "--out", str(out)], "bin.json", "not a text")
    refused(capsys, ["simulate", "--controller", "pid", "--reference", str(tmp_path / "nope.json"),
                      "--out", str(out)], "nope.json", "does not exist")
    with pytest.raises(ValueError, match="nope.json"):
        SineSumReference.from_json(tmp_path / "nope.json")
    assert not out.exists()


# ---- physically invalid plants and references ----------------------------------------------
@pytest.mark.parametrize("overrides, words", [
    ({"Ps": 1e5}, ["Ps = 100000", "Pt = 100000"]),  # equal: was reported as "success"
    ({"Ps": 5e4}, ["Ps = 50000"]),
    ({"L": 1e-12}, ["L", "1e-12"]),
    ({"V10": 1e-9}, ["V10", "1e-09"]),
    ({"V20": 5e-6}, ["V20", "5e-06"]),
    ({"x0": 0.6}, ["x0", "0.6"]),
    ({"x0": -0.01}, ["x0", "-0.01"]),
])
def test_physically_invalid_plantsrefused(tmp_path, capsys, overrides, words):
    with pytest.raises(ValueError) as e:
        ej.ehs_preset("paper", **overrides)
    for w in words:
        assert w in str(e.value)
    with pytest.raises(ValueError):
        ej.make_plant("ehs-valve", "paper", **overrides)
    p = write_file(tmp_path, "p.json", json.dumps(overrides))
    out = tmp_path / "o.npz"
    refused(capsys, ["simulate", "--controller", "pid", "--plant", p, "--out", str(out)], "p.json", *words)
    assert not out.exists()


def test_plausibility_checks_skip_traced_values():
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    plant = ej.ehs_preset("paper")
    out = jax.vmap(lambda ps: eqx.tree_at(lambda q: q.Ps, plant, ps).Ps * 1.0)(jnp.array([2e6, 1e7]))
    assert out.shape == (2,)
    valve = ej.make_plant("ehs-valve")
    assert valve.Ps == plant.Ps


@pytest.mark.parametrize("ref, words", [
    ({"offset": 0.45, "sines": [{"amplitude": 0.2, "frequency_hz": 0.5}]}, ["0.65", "range"]),
    ({"offset": -0.1, "sines": [{"amplitude": 0.05, "frequency_hz": 0.5}]}, ["-0.15", "range"]),
    ({"offset": 0.25, "sines": [{"amplitude": 0.1, "frequency_hz": 0.5}, {"amplitude": 0.2, "frequency_hz": 2}]},
     ["0.55", "range"]),
    ({"offset": 0.25, "sines": [{"amplitude": 0.01, "frequency_hz": 500}]}, ["500", "50 Hz"]),
])
def test_reference_outside_the_strokerefused(tmp_path, capsys, ref, words):
    r = write_file(tmp_path, "r.json", json.dumps(ref))
    out = tmp_path / "o.npz"
    for command, extra in (("simulate", []), ("sweep", ["--param", "Kp=400:600:2"]),
                           ("montecarlo", ["--samples", "2"])):
        refused(capsys, [command, "--controller", "pid", "--reference", r, *extra, "--out", str(out)], *words)
    assert not out.exists()


def test_reference_bounds_and_check():
    r = ej.paper_reference()
    lo, hi = r.bounds()
    assert lo == pytest.approx(0.05) and hi == pytest.approx(0.45)
    check_reference(r, (0.0, 0.5))
    # constant terms (f = 0) are exact; several sines are bounded by the sum of amplitudes
    r2 = SineSumReference(0.1, [0.2, 0.05, 0.1], [0.0, 1.0, 3.0], [math.pi / 2, 0.0, 0.0])
    assert r2.bounds() == pytest.approx((0.15, 0.45))
    with pytest.raises(ValueError, match="range"):
        check_reference(r, (0.1, 0.5))
    with pytest.raises(ValueError, match="Hz"):
        check_reference(SineSumReference(0.25, [0.01], [60.0]), (0.0, 0.5))


# ---- writing: permissions (the writer itself is tested in tests/test_io.py) -----------------
def test_unwritable_folder_refused_even_as_root(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(_io.os, "access", lambda path, mode: False)
    refused(capsys, ["simulate", "--controller", "pid", "--out", str(tmp_path / "x.npz")], "not writable")
    refused(capsys, ["reproduce", "--out", str(tmp_path / "rep")], "not writable")
    refused(capsys, ["sweep", "--controller", "pid", "--param", "Kp=1:2:2", "--out", str(tmp_path / "s.npz")],
             "not writable")
    assert listing(tmp_path) == []


# ---- a tuning run that produces non-finite gains stops, says so, exits non-zero --------------
@pytest.mark.slow
def test_tune_stops_on_non_finite_gains(tmp_path, capsys, monkeypatch):
    """(About 40 s each: the gradient of a PID rollout compiles.) Adam's first step moves
    log Kp by about the learning rate: 1e6 sends Kp to inf."""
    plant = ej.ehs_preset("paper")
    res = tune(plant, ej.PID(), ["Kp", "Ki"], t1=0.05, steps=3, learning_rate=1e6)
    assert res.meta["stopped"] and "non-finite" in res.meta["stopped"]
    assert res.history["cost"].shape[0] < 4
    assert all(math.isfinite(v) for v in res.best_gains.values())
    monkeypatch.setattr(_tune, "tune", tune)
    out = tmp_path / "t.json"
    code = main(["tune", "--controller", "pid", "--params", "Kp,Ki", "--lr", "1e6", "--steps", "2", "--t1", "0.05",
                 "--no-evaluate", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "non-finite" in err and "--lr" in err
    assert listing(tmp_path) == []
