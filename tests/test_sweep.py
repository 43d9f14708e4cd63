"""Batched sweeps (ehsjax/_batch/_sweep.py): equal to single runs, failures isolated, no
recompiles, two devices, and on the sampled (digital) loop (`sweep(..., sampled=...)`)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import SAMPLED_LOOP as LOOP
from helpers import SAMPLED_T1 as T1

import ehsjax as ej
from ehsjax._app._cli._sweep import parse_range
from ehsjax._batch._params import grid, random_samples
from ehsjax._batch._sweep import _batched, sweep


def test_sweep_equals_single_runs_and_isolates_failures(plant):
    # The middle configuration is deliberately unstable (it leaves the stroke).
    params = {"Kp": np.array([500.0, 300.0, 500.0]), "Ki": np.array([1e4, 1e4, 2e4]),
              "Fext": np.array([10.0, 2000.0, 10.0])}
    r = sweep(plant, ej.PID(), params, t1=0.6, chunk_size=3, progress=False)
    assert r.result.tolist() == [0, 1, 0]
    assert not r.metrics["success"][1] and np.isinf(r.metrics["rms_error_steady"][1])
    for i in (0, 2):
        s = ej.simulate(plant.replace(Fext=float(params["Fext"][i])),
                        ej.PID(Kp=params["Kp"][i], Ki=params["Ki"][i]), t1=0.6)
        for k in ("max_abs_error_steady", "rms_error_steady", "peak_abs_error_transient", "max_abs_u"):
            # vmapped arithmetic rounds differently; the adaptive step sequence then
            # differs at the solver's tolerance (rtol 1e-9 of x1 ~ 0.25 m)
            tol = 1e-6 if k == "max_abs_u" else 2e-9
            assert r.metrics[k][i] == pytest.approx(s.metrics[k], abs=tol), k
            assert np.isfinite(r.metrics[k][i])


def test_new_values_do_not_recompile(plant):
    params = {"Kp": np.array([400.0, 600.0])}
    sweep(plant, ej.PID(), params, t1=0.2, chunk_size=2, progress=False)
    n = _batched._cached._cache_size()
    sweep(plant, ej.PID(), {"Kp": np.array([450.0, 650.0])}, t1=0.2, chunk_size=2, progress=False)
    sweep(plant, ej.PID(Ki=2e4), {"Kp": np.array([1.0, 2.0, 3.0, 4.0])}, t1=0.2, chunk_size=2, progress=False)
    assert _batched._cached._cache_size() == n


def test_plant_parameters_and_random_samples(plant):
    prm = random_samples({"m": (0.3, 0.35), "beta": (1.2e9, 1.8e9)}, 4, seed=3)
    prm2 = random_samples({"m": (0.3, 0.35), "beta": (1.2e9, 1.8e9)}, 4, seed=3)
    np.testing.assert_array_equal(prm["m"], prm2["m"])
    r = sweep(plant, ej.PID(), prm, t1=0.3, chunk_size=4, progress=False)
    assert r.n == 4 and np.all(r.result == 0)
    best = r.best("rms_error_steady", 2)
    assert best[0]["rms_error_steady"] <= best[1]["rms_error_steady"]


@pytest.mark.parametrize(
    "params, word",
    [({"kappa9": np.array([1.0])}, "kappa9"), ({"Kp": np.array([])}, "non-empty"),
     ({"Kp": np.array([1.0, np.nan])}, "non-finite"), ({"m": np.array([0.3, -1.0])}, "m"),
     ({"Kp": np.array([1.0]), "Ki": np.array([1.0, 2.0])}, "equal lengths"), ({}, "nothing")],
)
def test_bad_sweeps(plant, params, word):
    with pytest.raises(ValueError, match=word):
        sweep(plant, ej.PID(), params, t1=0.2, progress=False)


def test_ranges():
    assert parse_range("kappa1=100:1000:8") == ("kappa1", 100.0, 1000.0, 8)
    for bad in ("kappa1=1000:100:8", "kappa1=1:2:0", "kappa1", "kappa1=1:2"):
        with pytest.raises(ValueError):
            parse_range(bad)
    g = grid({"a": (1.0, 2.0, 3), "b": (1.0, 10.0, 2)}, log=True)
    assert len(g["a"]) == 6 and g["b"].max() == pytest.approx(10.0)
    with pytest.raises(ValueError, match="limit"):
        grid({"a": (1.0, 2.0, 5000), "b": (1.0, 2.0, 5000)})


_TWO_DEVICE_SCRIPT = r"""
import json, numpy as np, jax
import ehsjax as ej
from ehsjax._batch._sweep import sweep
assert len(jax.devices()) == 2, jax.devices()
p = ej.ehs_preset("paper")
prm = {"Kp": np.array([300.0, 400.0, 500.0, 600.0]), "Kd": np.array([0.01, 0.02, 0.01, 0.0])}
r = sweep(p, ej.PID(), prm, t1=0.4, chunk_size=4, progress=False)
print(json.dumps({"devices": r.meta["devices"], "rms": r.metrics["rms_error_steady"].tolist(),
                  "result": r.result.tolist()}))
"""


def test_two_cpu_devices_give_the_single_device_answer(plant):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", _TWO_DEVICE_SCRIPT], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    two = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(two["devices"]) == 2
    prm = {"Kp": np.array([300.0, 400.0, 500.0, 600.0]), "Kd": np.array([0.01, 0.02, 0.01, 0.0])}
    one = sweep(plant, ej.PID(), prm, t1=0.4, chunk_size=4, progress=False)
    assert two["result"] == one.result.tolist()
    np.testing.assert_allclose(two["rms"], one.metrics["rms_error_steady"], rtol=0, atol=2e-9)


# ---- on the sampled (digital) loop: sweep(..., sampled=SampledLoop(...)) ------------------------------
def _single(plant, loop=LOOP):
    return ej.simulate_sampled(plant, ej.PID(), t1=T1, Ts=loop.Ts, controller_update=loop.method, delay=loop.delay,
                               bits=loop.bits, noise=loop.noise, seed=loop.seed, save_samples=False)


def test_sweep_members_are_simulate_sampled_and_a_diverging_member_is_flagged(plant):
    # the middle member carries a 2 kN load: it leaves the stroke (code 1)
    params = {"Fext": np.array([10.0, 2000.0, 400.0])}
    r = sweep(plant, ej.PID(), params, t1=T1, chunk_size=3, progress=False, sampled=LOOP)
    assert r.result.tolist() == [0, 1, 0]
    assert not r.metrics["success"][1] and np.isinf(r.metrics["max_abs_error_steady"][1])
    for i in (0, 2):
        s = _single(plant.replace(Fext=float(params["Fext"][i])))
        assert s.result == 0
        assert r.num_steps[i] > 0
        for k in ("max_abs_error_steady", "rms_error_steady", "peak_abs_error_transient", "max_abs_u"):
            # vmapped arithmetic rounds differently; the adaptive steps then differ at the solver's tolerance
            tol = 1e-6 if k == "max_abs_u" else 1e-9
            assert np.isfinite(r.metrics[k][i])
            assert r.metrics[k][i] == pytest.approx(s.metrics[k], abs=tol), k
    # the two members differ, so the equality above is not that of a constant
    assert abs(r.metrics["max_abs_u"][0] - r.metrics["max_abs_u"][2]) > 1.0
    s = r.meta["sampled_loop"]
    assert (s["Ts"], s["method"], s["delay_samples"], s["bits"], s["noise"], s["seed"]) == (1e-3, "euler", 1, 16,
                                                                                            2e-6, 3)
    assert s["y_range"] == [0.0, float(plant.L)] and s["interval_max_steps"] > 0
    assert "DigitalController" in r.meta["loop"] and "per sampling interval" in r.meta["metric_grid"]


@pytest.mark.parametrize("loop, kw, named", [
    (ej.SampledLoop(Ts=0.5), {}, "Ts=0.5"),
    (ej.SampledLoop(Ts=1e-3, bits=40), {}, "bits=40"),
    (ej.SampledLoop(Ts=1e-3, delay=2), {}, "delay=2"),
    (ej.SampledLoop(Ts=1e-3, method="rk4"), {}, "method='rk4'"),
    (ej.SampledLoop(Ts=1e-3, bits=16, y_range=(0.3, 0.4)), {}, "does not contain the reference"),
    ("1e-3", {}, "sampled='1e-3'"),
    (ej.SampledLoop(Ts=1e-3), {"order": "pilot"}, "pilot"),
])
def test_sweep_refuses_a_bad_sampled_loop_before_computing(plant, loop, kw, named):
    with pytest.raises(ValueError, match=named.replace("(", r"\(").replace(")", r"\)")):
        sweep(plant, ej.PID(), {"Kp": np.array([300.0, 500.0])}, t1=T1, progress=False, sampled=loop, **kw)


@pytest.mark.slow
def test_cli_sweep_on_the_sampled_loop_writes_how_it_was_run(tmp_path, capsys):
    from ehsjax._app._cli import main

    out = tmp_path / "r.npz"
    argv = ["sweep", "--controller", "pid", "--param", "Kp=300:500:2", "--t1", "0.2", "--sample-period", "1e-3",
            "--delay", "1", "--bits", "16", "--out", str(out), "--yes", "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "digital sampled loop at Ts = 0.001 s" in text and "16-bit" in text
    r = ej.load(str(out))
    assert r.meta["sampled_loop"]["delay_samples"] == 1 and r.result.tolist() == [0, 0]
