"""Monte Carlo robustness (ehsjax/_batch/_montecarlo.py): the checks of its input, a tiny
run through the function and the command line, and runs on the sampled (digital) loop
(`montecarlo(..., sampled=...)`)."""

import json

import numpy as np
import pytest
from helpers import SAMPLED_LOOP as LOOP
from helpers import SAMPLED_T1 as T1

import ehsjax as ej
from ehsjax._batch._montecarlo import (
    MC_PARAMETERS,
    check_montecarlo,
    montecarlo,
    parameter_box,
)


def test_montecarlo_validation():
    for bad in (0.0, 1.0, -0.1, float("nan"), 1.5):
        with pytest.raises(ValueError, match="spread"):
            check_montecarlo(4, bad)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="samples"):
            check_montecarlo(bad, 0.2)
    plant = ej.ehs_preset("paper")
    with pytest.raises(ValueError, match="nosuch"):
        parameter_box(plant, 0.2, ("m", "nosuch"))
    with pytest.raises(ValueError, match="spread"):
        montecarlo(plant, ej.PID(), 4, 0.0)
    box = parameter_box(plant, 0.2)
    assert set(box) == set(MC_PARAMETERS)
    assert box["m"] == pytest.approx((0.327 * 0.8, 0.327 * 1.2))


def test_montecarlo_tiny_run_and_cli(tmp_path):
    from ehsjax._app._cli import build_parser

    parser = build_parser()
    out = tmp_path / "mc.npz"
    args = parser.parse_args(["montecarlo", "--controller", "pid", "--samples", "4", "--spread", "0.2", "--seed", "3",
                              "--t1", "0.5", "--out", str(out), "--plot", str(tmp_path / "mc.png")])
    assert args.func(args) == 0
    z = np.load(out)
    meta = json.loads(str(z["meta"]))
    table = meta["montecarlo"]["table"]
    assert table["samples"] == 4 and 0.0 <= table["fraction_stable"] <= 1.0
    q = [v for v in table["max_abs_error_steady"] if v is not None]
    assert q == sorted(q)
    plant = ej.ehs_preset("paper")
    for n in MC_PARAMETERS:
        v = z[f"param_{n}"]
        base = plant.parameters()[n]
        assert np.all(v >= 0.8 * base - 1e-30) and np.all(v <= 1.2 * base + 1e-30)
    assert (tmp_path / "mc.png").stat().st_size > 0
    # the function gives the same table (same seed -> same plants)
    mc = montecarlo(plant, ej.PID(), 4, 0.2, 3, 0.5, progress=False)
    assert mc.table == table
    np.testing.assert_array_equal(mc.sweep.params["beta"], z["param_beta"])
    assert ej.plot.fig_montecarlo(mc) is not None


# ---- on the sampled (digital) loop ---------------------------------------------------------
def test_montecarlo_runs_the_sampled_loop(plant):
    # the same loop and the same drawn parameter as the sampled sweep of tests/test_sweep.py: one compiled sweep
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
