"""The continuous closed loop (`simulate`, ehsjax/_loop/_continuous.py): tracking of the
paper's PID and BSC, the default solver against a tight reference, no recompiles, bad input."""

import numpy as np
import pytest

import ehsjax as ej


@pytest.fixture(scope="module")
def pid_run(plant):
    return ej.simulate(plant, ej.PID(), t1=4.0)


@pytest.fixture(scope="module")
def bsc_run(plant):
    return ej.simulate(plant, ej.Backstepping(), t1=4.0)


def test_pid_tracks_at_the_measured_level(pid_run):
    m = pid_run.metrics
    assert m["success"]
    # An independent scipy model measured 5.3e-4 m and |u| up to 127 V (DOMAIN.md);
    # the paper reports 1.15e-4 m (see README for the difference).
    assert 4.5e-4 < m["max_abs_error_steady"] < 6.5e-4
    assert 110 < m["max_abs_u"] < 140
    assert m["rms_error_steady"] < m["max_abs_error_steady"]


def test_bsc_tracks_below_the_papers_level(bsc_run, pid_run):
    m = bsc_run.metrics
    assert m["success"]
    assert m["max_abs_error_steady"] <= 2.5e-5
    assert m["max_abs_error_steady"] < 2e-6  # filter-lag level, ~5.8e-7 m
    assert m["max_abs_error_steady"] < 0.01 * pid_run.metrics["max_abs_error_steady"]


def test_records_say_how_numbers_were_obtained(bsc_run):
    meta = bsc_run.meta
    assert meta["solver"]["method"] == ej.DEFAULT_SOLVER.method
    assert meta["solver"]["rtol"] == ej.DEFAULT_SOLVER.rtol
    assert meta["steady_window"] == [2.0, 4.0]
    assert meta["t1"] == 4.0
    assert set(meta["plant_parameters"]) >= {"L", "A1", "A2", "m", "b1", "b2", "b3", "Fext", "beta", "V10", "V20", "kt", "Ps", "Pt", "Ct"}
    assert bsc_run.stats["num_steps"] > 0


def test_default_solver_matches_tight_reference_pid(plant, pid_run):
    ref = ej.simulate(plant, ej.PID(), t1=4.0, options=ej.Options(solver=ej.REFERENCE_SOLVER))
    assert ref.metrics["success"]
    assert np.max(np.abs(pid_run.error_metric - ref.error_metric)) < 1e-8


@pytest.mark.slow
def test_default_solver_matches_tight_reference_bsc(plant, bsc_run):
    ref = ej.simulate(plant, ej.Backstepping(), t1=4.0, options=ej.Options(solver=ej.REFERENCE_SOLVER))
    assert ref.metrics["success"]
    assert np.max(np.abs(bsc_run.error_metric - ref.error_metric)) < 1e-8


def test_new_gains_do_not_recompile(plant):
    from ehsjax._loop._continuous import _simulate_jit

    ej.simulate(plant, ej.PID(), t1=0.2)
    before = _simulate_jit._cached._cache_size()
    ej.simulate(plant, ej.PID(Kp=400.0, Ki=2e4), t1=0.2)
    ej.simulate(plant.replace(m=0.4), ej.PID(Kd=0.02), t1=0.2)
    ej.simulate(plant, ej.PID().with_gains({"Kp": 450.0, "Ki": 3e4}), t1=0.2)
    assert _simulate_jit._cached._cache_size() == before


def test_literal_proposed_diverges_and_is_flagged(plant):
    # Without the stall check it leaves the stroke at t ~ 0.028 s (code 1) after ~2e6
    # ever smaller steps; the check stops it within its first few milliseconds (code 4).
    s = ej.simulate(plant, ej.paper_proposed(), t1=0.05)
    assert s.result == 4 and not s.metrics["success"]
    assert s.stats["num_steps"] < 60_000
    assert "stalled" in s.meta["result_text"]
    assert s.metrics["max_abs_error_steady"] == np.inf  # flagged, never NaN


@pytest.mark.parametrize("t1", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_horizon(plant, t1):
    with pytest.raises(ValueError, match="t1"):
        ej.simulate(plant, ej.PID(), t1=t1)


def test_order_mismatch(plant):
    with pytest.raises(ValueError, match="order"):
        ej.simulate(plant, ej.Backstepping(kappa=(1.0, 2.0), eta=(1.0, 1.0), tau=1e-3), t1=0.1)


def test_bad_solver():
    with pytest.raises(ValueError, match="method"):
        ej.Solver("rk99")
    with pytest.raises(ValueError, match="rtol"):
        ej.Solver("tsit5", rtol=1e-6)


# A second, independent tight reference: Dopri8 at 1e-12 on the scaled states (another
# method, another state scaling; on the order-4 valve plant REFERENCE_SOLVER needs more
# than its 4e6-step budget for 2 s).
TIGHT_SCALED = ej.Options(solver=ej.SCALED_REFERENCE_SOLVER)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["proposed-revised", "proposed-valve"])
def test_default_solver_matches_tight_reference_backstepping_loops(name):
    plant = ej.ehs_valve_preset() if name == "proposed-valve" else ej.ehs_preset("paper")
    c = ej.make_controller(name, plant)
    run = ej.simulate(plant, c, t1=2.0)
    ref = ej.simulate(plant, c, t1=2.0, options=TIGHT_SCALED)
    assert run.metrics["success"] and ref.metrics["success"]
    assert np.max(np.abs(run.error_metric - ref.error_metric)) < 1e-8


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pid", "adrc"])
def test_default_solver_matches_tight_reference_pid_and_adrc(name):
    """With the default's step cap (ADRC: its 7 800 1/s observer mode caps the step at
    6e-4 s) and stall check, like the other loops above."""
    plant = ej.ehs_preset("paper")
    c = ej.make_controller(name, plant)
    run = ej.simulate(plant, c, t1=2.0)
    ref = ej.simulate(plant, c, t1=2.0, options=ej.Options(solver=ej.REFERENCE_SOLVER))
    assert run.metrics["success"] and ref.metrics["success"]
    assert np.max(np.abs(run.error_metric - ref.error_metric)) < 1e-8
