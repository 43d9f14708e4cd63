"""Results a user can keep (ehsjax/_core/_result.py): save -> ehsjax.load round-trips
every field (and in a fresh process plots and summarises), bad files are refused naming
the file, nothing is ever unpickled. The step-response metrics are tested in
tests/test_metrics.py, damaged checkpoint chunks in tests/test_checkpoint.py."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from helpers import RESULTS_T1 as T1
from helpers import SCENARIO_SPEC as SPEC

import ehsjax as ej
from ehsjax._core._result import FORMAT_VERSION, HEADER


@pytest.fixture(scope="module")
def results():
    """Every kind of result, each from a tiny run."""
    plant = ej.ehs_preset("paper")
    c = ej.make_controller("pid", plant)
    cert = ej.scenario_certificate(plant, c, SPEC, n_samples=4, epsilon=0.2, beta=0.2, seed=0, t1=T1)
    return {
        "Simulation": ej.simulate(plant, c, t1=T1),
        "SampledSimulation": ej.simulate_sampled(plant, c, t1=T1, Ts=1e-3),
        "SweepResult": ej.sweep(plant, c, {"Kp": np.array([300.0, 600.0]), "Ki": np.array([5e3, 9e3])}, t1=T1),
        "TuneResult": ej.tune(plant, c, ["Kp", "Ki"], t1=T1, steps=2, learning_rate=0.1, log=lambda *a: None),
        "MonteCarloResult": ej.montecarlo(plant, c, 3, t1=T1),
        "ScenarioCertificate": cert,
        "FalsificationResult": ej.falsify(plant, c, SPEC, init=cert, starts=1, steps=1, learning_rate=0.5, t1=T1,
                                          seed=0),
        "Certificate": ej.certify(ej.make_controller("proposed-revised", plant), plant),
        "RobustTuneResult": ej.tune_robust(plant, c, SPEC, ("Kp",), train_samples=2, steps=1, t1=T1,
                                           certify_samples=2),
    }


def _same(a, b, where="result"):
    """Deep equality: same types, arrays equal with dtype and shape (NaN equal to NaN)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), f"{where}: {type(a)} {a!r} != {type(b)} {b!r}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray) or type(a).__module__.startswith("jax"):
        a = np.asarray(a)
        assert isinstance(b, np.ndarray), f"{where}: array came back as {type(b)}"
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), where
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _round_trip_in_a_fresh_process(results, tmp_path):
    paths = {}
    for kind, res in results.items():
        p = tmp_path / f"{kind}.npz"
        assert res.save(p) == p
        back = ej.load(p)
        _same(res, back, kind)
        assert repr(back) == repr(res) and repr(res).startswith(kind)
        paths[kind] = str(p)
    code = (
        "import json, sys, matplotlib; matplotlib.use('Agg'); import ehsjax as ej\n"
        "out = {}\n"
        "for kind, p in json.loads(sys.argv[1]).items():\n"
        "    r = ej.load(p); fig = r.plot()\n"
        "    out[kind] = [type(r).__name__, len(fig.axes), r.summary().splitlines()[0]]\n"
        "print(json.dumps(out))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(paths)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    for kind in paths:
        assert got[kind][0] == kind and got[kind][1] >= 1 and got[kind][2] == kind


def test_simulation_sweep_and_certificate_round_trip_and_plot_in_a_fresh_process(basic, tmp_path):
    _round_trip_in_a_fresh_process(basic, tmp_path)


@pytest.mark.slow
def test_every_result_round_trips_and_plots_in_a_fresh_process(results, tmp_path):
    assert set(results) == set(ej._core._result.result_kinds())
    _round_trip_in_a_fresh_process(results, tmp_path)


def test_summary_states_values_units_and_how(basic):
    text = basic["Simulation"].summary()
    m = basic["Simulation"].metrics
    assert f"{m['rms_error_steady']:.4g} m" in text and f"{m['max_abs_u']:.4g} V" in text
    assert "settling_time" in text and "solver" in text and "t1 0.2 s" in text
    assert "shape" not in text and "f64[" not in text


def test_tables(basic):
    pd = pytest.importorskip("pandas")
    df = basic["SweepResult"].to_dataframe()
    assert isinstance(df, pd.DataFrame) and list(df["Kp"]) == [300.0, 600.0]
    assert "settling_time" in df.columns and "result" in df.columns
    sim = basic["Simulation"].to_dataframe()
    assert list(sim.columns[:5]) == ["t", "x", "v", "P1", "P2"] and len(sim) == len(basic["Simulation"].t)


def test_a_sweep_file_keeps_the_names_the_cli_always_wrote(basic, tmp_path):
    p = tmp_path / "s.npz"
    basic["SweepResult"].save(p)
    z = np.load(p, allow_pickle=False)
    for k in ("param_Kp", "param_Ki", "rms_error_steady", "settling_time", "result", "num_steps", "meta"):
        assert k in z.files
    assert json.loads(str(z["meta"]))["controller"] == "pid"


# ---- bad files ---------------------------------------------------------------------------
def test_bad_files_are_refused_naming_the_file(basic, tmp_path):
    good = tmp_path / "good.npz"
    basic["SweepResult"].save(good)
    with pytest.raises(ValueError, match="no result file"):
        ej.load(tmp_path / "missing.npz")
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(ValueError, match=r"text\.npz.*not an ehsjax result file"):
        ej.load(text)
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.arange(3))
    with pytest.raises(ValueError, match=r"plain\.npz.*not an ehsjax result file"):
        ej.load(plain)
    raw = good.read_bytes()
    for frac in (0.3, 0.9):
        cut = tmp_path / f"cut{frac}.npz"
        cut.write_bytes(raw[: int(len(raw) * frac)])
        with pytest.raises(ValueError, match=f"cut{frac}"):
            ej.load(cut)
    # a newer format
    newer = tmp_path / "newer.npz"
    with np.load(good, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays[HEADER]))
    header["version"] = FORMAT_VERSION + 1
    arrays[HEADER] = np.asarray(json.dumps(header))
    np.savez(newer, **arrays)
    with pytest.raises(ValueError, match=rf"newer\.npz.*format {FORMAT_VERSION + 1}.*upgrade"):
        ej.load(newer)


class _Boom:
    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(_Boom.target),))


def test_load_never_unpickles(basic, tmp_path):
    _Boom.target = str(tmp_path / "pwned")
    evil = tmp_path / "evil.npz"
    with np.load(_saved(basic, tmp_path), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays[HEADER]))
    header["fields"]["result"] = {"__array__": "payload"}
    arrays[HEADER] = np.asarray(json.dumps(header))
    arrays["payload"] = np.array([_Boom()], dtype=object)
    np.savez(evil, **arrays)
    with pytest.raises(ValueError, match="evil"):
        ej.load(evil)
    assert not (tmp_path / "pwned").exists()


def _saved(basic, tmp_path):
    p = tmp_path / "base.npz"
    basic["SweepResult"].save(p)
    return p


def test_save_refuses_bad_paths_before_writing(basic, tmp_path):
    with pytest.raises(ValueError, match="no-such-folder"):
        basic["Simulation"].save(tmp_path / "no-such-folder" / "s.npz")
    with pytest.raises(ValueError, match=r"s\.json"):
        basic["Simulation"].save(tmp_path / "s.json")
    assert not list(tmp_path.iterdir())


def test_plotting_without_a_successful_run_is_refused(basic):
    sw = dataclasses.replace(basic["SweepResult"], result=np.full(2, 2, dtype=np.int32))
    with pytest.raises(ValueError, match="no successful run"):
        sw.plot()
    sim = dataclasses.replace(basic["Simulation"], result=1)
    with pytest.raises(ValueError, match="result 1"):
        sim.plot()
    with pytest.raises(ValueError, match="unknown metric 'nope'"):
        basic["SweepResult"].plot(metric="nope")
