"""Sweeps and Monte Carlo over the digital sampled loop: `sweep(..., sampled=SampledLoop(...))`,
`montecarlo(..., sampled=...)` and the CLI's sampled-loop flags."""

import numpy as np
import pytest

import ehsjax as ej
from ehsjax._batch._montecarlo import montecarlo
from ehsjax._batch._sweep import sweep

T1 = 0.3
# PID at 1 kHz with every option of the digital loop on: a one-sample delay, a 16-bit
# sensor over the stroke, uniform noise of a quarter LSB (seeded)
LOOP = ej.SampledLoop(Ts=1e-3, method="euler", delay=1, bits=16, noise=2e-6, seed=3)


@pytest.fixture(scope="module")
def plant():
    return ej.ehs_preset("paper")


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


def test_montecarlo_runs_the_sampled_loop(plant):
    # the same loop and the same drawn parameter as the sweep above: the compiled sweep is reused
    mc = montecarlo(plant, ej.PID(), 3, spread=0.5, seed=2, t1=T1, names=("Fext",), sampled=LOOP, chunk_size=3)
    assert mc.sweep.result.tolist() == [0, 0, 0] and mc.table["stable"] == 3
    assert np.all(np.isfinite(mc.sweep.metrics["max_abs_error_steady"]))
    s = mc.sweep.meta["sampled_loop"]
    assert (s["method"], s["delay_samples"], s["bits"], s["n_samples"]) == ("euler", 1, 16, 300)


@pytest.mark.slow
def test_montecarlo_members_are_simulate_sampled_of_the_drawn_plants(plant):
    loop = ej.SampledLoop(Ts=1e-3, method="zoh")
    mc = montecarlo(plant, ej.PID(), 3, spread=0.1, seed=2, t1=T1, names=("m", "beta"), sampled=loop,
                    chunk_size=3)
    assert mc.sweep.result.tolist() == [0, 0, 0] and mc.table["stable"] == 3
    for i in range(3):
        pi = plant.replace(m=float(mc.sweep.params["m"][i]), beta=float(mc.sweep.params["beta"][i]))
        s = ej.simulate_sampled(pi, ej.PID(), t1=T1, Ts=1e-3, controller_update="zoh", save_samples=False)
        assert mc.sweep.metrics["max_abs_error_steady"][i] == pytest.approx(s.metrics["max_abs_error_steady"],
                                                                            abs=1e-9)
    # the sampled loop is not the continuous one
    c = ej.simulate(pi, ej.PID(), t1=T1)
    assert abs(c.metrics["max_abs_error_steady"] - s.metrics["max_abs_error_steady"]) > 1e-6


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


@pytest.mark.parametrize("extra, named", [
    (["--sample-period", "0"], "--sample-period"),
    (["--sample-period", "1.0"], "--sample-period"),
    (["--sample-period", "1e-3", "--bits", "40"], "--bits"),
    (["--sample-period", "1e-3", "--delay", "2"], "delay=2"),
    (["--sample-period", "1e-3", "--method", "rk4"], "method='rk4'"),
    (["--sample-period", "1e-3", "--bits", "16", "--y-range", "0.3,0.4"], "does not contain the reference"),
    (["--sample-period", "1e-3", "--y-range", "0,0.5"], "--bits"),
    (["--sample-period", "1e-3", "--noise", "-1"], "--noise"),
    (["--sample-period", "1e-3", "--noise-model", "pink"], "noise_model='pink'"),
    (["--sample-period", "1e-3", "--u-limit", "0"], "--u-limit"),
    (["--sample-period", "1e-3", "--interval-steps", "0"], "--interval-steps"),
    (["--delay", "1"], "--sample-period"),
])
@pytest.mark.parametrize("command", ["sweep", "montecarlo"])
def test_cli_sampled_flags_refuse_bad_input_with_exit_2_and_no_file(tmp_path, capsys, command, extra, named):
    from ehsjax._app._cli import main

    out = tmp_path / "r.npz"
    base = (["sweep", "--controller", "pid", "--param", "Kp=300:500:2", "--t1", "0.3"] if command == "sweep" else
            ["montecarlo", "--controller", "pid", "--samples", "2", "--t1", "0.3"])
    assert main(base + extra + ["--out", str(out), "--yes"]) == 2
    assert named in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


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
