"""Step-response metrics (`step_info`, ehsjax/_core/_metrics.py) against python-control's
`step_info` on linear loops, the thresholds refused outside (0, 1), and a failed run's
metrics inf, never NaN."""

import numpy as np
import pytest

import ehsjax as ej

LOOPS = [  # (c1, c2, g1, g2, Kp, Ki, Kd): x1' = -c1 x1 + g1 x2, x2' = -c2 x2 + g2 u, PID on x1
    (0.5, 1.0, 1.0, 2.0, 3.0, 1.0, 0.5),  # underdamped: overshoot about 17%, settling 3.6 s
    (2.0, 3.0, 1.0, 2.0, 8.0, 10.0, 1.0),  # no overshoot: rise 0.65 s, settling 2.6 s
]


@pytest.mark.parametrize("loop", [LOOPS[0], pytest.param(LOOPS[1], marks=pytest.mark.slow)])
def test_step_metrics_match_python_control(loop):
    control = pytest.importorskip("control")
    c1, c2, g1, g2, kp, ki, kd = loop
    cc = np.array([c1, c2])
    plant = ej.ChainPlant(g=[g1, g2], f=lambda x: -cc * x)
    r = 1.0
    sim = ej.simulate(plant, ej.PID(Kp=kp, Ki=ki, Kd=kd), ej.SineSumReference(r, [0.0], [1.0]), t1=12.0)
    assert sim.result == 0
    A = np.array([[-c1, g1, 0.0], [-g2 * kp, -c2 - g2 * kd, g2 * ki], [-1.0, 0.0, 0.0]])
    B = np.array([[0.0], [g2 * kp], [1.0]])
    T = sim.t_metric
    _, y = control.step_response(control.ss(A, B, np.array([[1.0, 0.0, 0.0]]), 0.0), T)
    y = r * np.asarray(y)
    assert np.max(np.abs(y - (sim.error_metric + r))) < 1e-6  # the same loop, integrated by both
    want = control.step_info(y, T, yfinal=r)
    dt = T[1] - T[0]
    m = sim.metrics
    assert m["overshoot"] == pytest.approx(want["Overshoot"], abs=1e-3)
    assert abs(m["rise_time"] - want["RiseTime"]) <= 2 * dt
    assert abs(m["settling_time"] - want["SettlingTime"]) <= 2 * dt
    # on the same samples the definitions agree exactly
    same = control.step_info(sim.error_metric + r, T, yfinal=r)
    assert (m["overshoot"], m["rise_time"], m["settling_time"]) == pytest.approx(
        (same["Overshoot"], same["RiseTime"], same["SettlingTime"]), rel=1e-12)
    e, u = y - r, np.asarray(sim.u_metric)
    assert m["iae"] == pytest.approx(np.trapezoid(np.abs(e), T), rel=1e-5)
    assert m["ise"] == pytest.approx(np.trapezoid(e * e, T), rel=1e-5)
    assert m["itae"] == pytest.approx(np.trapezoid(T * np.abs(e), T), rel=1e-5)
    assert m["input_energy"] == pytest.approx(np.trapezoid(u * u, T), rel=1e-12)
    assert m["total_variation_u"] == pytest.approx(np.sum(np.abs(np.diff(u))), rel=1e-12)
    assert m["steady_state_error"] == pytest.approx(sim.error_metric[-1], rel=1e-12)
    # other thresholds: a 5% band settles no later, a 5-95% rise is no shorter
    wide = ej.step_info(sim, rise=(0.05, 0.95), settling=0.05)
    assert wide["settling_time"] <= m["settling_time"] and wide["rise_time"] >= m["rise_time"]
    info5 = control.step_info(sim.error_metric + r, T, yfinal=r, SettlingTimeThreshold=0.05,
                              RiseTimeLimits=(0.05, 0.95))
    assert wide["settling_time"] == pytest.approx(info5["SettlingTime"], rel=1e-12)
    assert wide["rise_time"] == pytest.approx(info5["RiseTime"], rel=1e-12)


@pytest.mark.parametrize("kw", [dict(settling=0.0), dict(settling=1.0), dict(settling=-0.1), dict(rise=(0.9, 0.1)),
                                dict(rise=(0.0, 0.9)), dict(rise=(0.1, 1.5)), dict(rise=0.5), dict(settling="2%")])
def test_thresholds_outside_0_1_are_refused(basic, kw):
    name = next(iter(kw))
    with pytest.raises(ValueError, match=name):
        ej.step_info(basic["Simulation"], **kw)


def test_a_failed_run_has_inf_step_metrics_never_nan():
    from ehsjax._core._metrics import step_metrics

    t = np.linspace(0, 1, 11)
    out = step_metrics(t, -np.ones(11), np.zeros(11), 1)
    assert all(np.isinf(float(v)) for v in out.values())
    flat = step_metrics(t, np.zeros(11), np.zeros(11), 0)  # no step to measure: times inf, integrals 0
    assert np.isinf(float(flat["settling_time"])) and float(flat["iae"]) == 0.0
