"""The sample rate a design needs (`sample_rate_search`, ehsjax/_batch/_sample_rate.py):
its lanes equal single sampled runs, the limits follow the spec, bad input is refused
(the function and `ehsjax sample-rate`)."""

import jax.numpy as jnp
import pytest

import ehsjax as ej
from ehsjax._loop._sampled import simulate_sampled


@pytest.mark.slow
def test_sample_rate_search_lanes_equal_single_runs_and_limits_follow_the_spec():
    plant = ej.ChainPlant((1.0, 2.0), (0.0, 0.5), (0.1, 0.0), f=lambda x: jnp.zeros_like(x))
    ref = ej.SineSumReference(0.3, 0.0, 0.0)
    pid = ej.PID(3.0, 1.0, 0.5)
    opt = ej.Options(metric_dt=0.2)  # one metric point per interval at every Ts of the grid
    grid = (0.02, 0.05, 0.2)
    r = ej.sample_rate_search(plant, pid, ref, 0.8, grid=grid, methods=("euler", "zoh"), bisect=1, options=opt,
                              factor=1.5)
    limit = 1.5 * r["continuous"]["max_abs_error_steady"]
    assert r["continuous"]["max_abs_error_steady"] > 0
    for row in r["rows"]:
        s = simulate_sampled(plant, pid, ref, 0.8, row["Ts"], options=opt, controller_update=row["method"],
                             save_samples=False)
        assert s.result == row["result"]
        if s.result == 0:
            assert row["max_abs_error_steady"] == pytest.approx(s.metrics["max_abs_error_steady"], rel=1e-9)
        assert row["meets_spec"] == (s.result == 0 and s.metrics["max_abs_error_steady"] <= limit)
    for lim in r["limits"]:
        rows = [x for x in r["rows"] if x["method"] == lim["method"]]
        passing = [x["Ts"] for x in rows if x["meets_spec"]]
        assert lim["Ts_max"] == (max(passing) if passing else None)
        if lim["first_failing_Ts"] is not None and lim["Ts_max"] is not None:
            assert lim["first_failing_Ts"] > lim["Ts_max"]
            assert not [x for x in rows if x["Ts"] == lim["first_failing_Ts"]][0]["meets_spec"]


def test_sample_rate_bad_input():
    plant = ej.ehs_preset("paper")
    with pytest.raises(ValueError, match="Ts=0.5"):
        ej.sample_rate_search(plant, ej.PID(), None, 0.2, grid=(1e-3, 0.5))
    with pytest.raises(ValueError, match="method='rk4'"):
        ej.sample_rate_search(plant, ej.PID(), None, 0.2, methods=("rk4",))
    with pytest.raises(ValueError, match="bits=40"):
        ej.sample_rate_search(plant, ej.PID(), None, 0.2, quantisations=(40,))
    with pytest.raises(ValueError, match="delay=2"):
        ej.sample_rate_search(plant, ej.PID(), None, 0.2, delays=(2,))


def test_sample_rate_cli_refuses_bad_input_before_computing(tmp_path, capsys):
    from ehsjax._app._cli import main

    assert main(["sample-rate", "--bits", "40", "--out", str(tmp_path / "a.json")]) == 2
    assert "--bits" in capsys.readouterr().err
    assert main(["sample-rate", "--controllers", "nope", "--out", str(tmp_path / "a.json")]) == 2
    assert main(["sample-rate", "--out", str(tmp_path / "missing" / "a.json")]) == 2
    assert main(["sample-rate", "--out", str(tmp_path / "a.npz")]) == 2
    assert "--out must end in .json" in capsys.readouterr().err
    assert main(["sample-rate", "--grid", "1e-3"]) == 2
    assert "--out FILE.json is required" in capsys.readouterr().err
    # the older flag still works, with a deprecation message
    assert main(["sample-rate", "--bits", "40", "--json", str(tmp_path / "a.json")]) == 2
    err = capsys.readouterr().err
    assert "--json is deprecated" in err and "--bits" in err
    assert not list(tmp_path.iterdir())
