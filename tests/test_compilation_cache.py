"""The loops' programs have no host callbacks, so that JAX's persistent compilation cache
keeps them between processes, and a process that reads them gets the same answers; one
loop program traces the vector field once."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import equinox._errors as eqx_errors
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._loop._state import checks_without_callbacks

CHILD = r"""
import json, numpy as np, jax.monitoring as mon
import ehsjax as ej
hits = []
mon.register_event_listener(lambda ev, **kw: hits.append(ev) if ev.endswith("/cache_hits") else None)
plant = ej.ehs_preset("paper")
c = ej.make_controller("proposed-revised", plant)
s = ej.simulate(plant, c, t1=0.2)
r = ej.sweep(plant, c, {"kappa1": [450.0, 550.0]}, t1=0.2)
t = ej.tune(plant, c, t1=0.2, steps=1)
d = ej.simulate_sampled(plant, c, t1=0.05, Ts=1e-3)
print(json.dumps({"simulate": s.metrics["iae"], "sweep": [float(v) for v in r.metrics["iae"]],
                  "tune": [float(np.min(v)) for v in t.history["cost"]], "sampled": d.metrics["iae"],
                  "hits": len(hits)}))
"""


def _run(cache) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT"))}
    env |= {"JAX_COMPILATION_CACHE_DIR": str(cache), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
            "JAX_EXPLAIN_CACHE_MISSES": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


@pytest.mark.slow  # two fresh processes, each compiling simulate, sweep, tune and the sampled loop
def test_every_loop_program_is_written_to_the_cache_and_read_back_with_the_same_answers(tmp_path):
    first, log = _run(tmp_path)
    # JAX says so (with JAX_EXPLAIN_CACHE_MISSES) for every program it will not store.
    assert "host callbacks" not in log, [line for line in log.splitlines() if "host callbacks" in line][:5]
    names = {p.name.split("-")[0] for p in tmp_path.iterdir()}
    assert {"jit__simulate_jit", "jit__tune_step"} <= names, sorted(names)
    second, _ = _run(tmp_path)
    assert second["hits"] > first["hits"] and second["hits"] >= len(names) - 2, (first["hits"], second["hits"])
    assert {k: v for k, v in second.items() if k != "hits"} == {k: v for k, v in first.items() if k != "hits"}


def test_the_checks_are_restored_after_a_loop_is_traced():
    before = eqx_errors.EQX_ON_ERROR
    with checks_without_callbacks():
        with checks_without_callbacks():
            inner = eqx_errors.EQX_ON_ERROR
        assert eqx_errors.EQX_ON_ERROR == inner
    assert eqx_errors.EQX_ON_ERROR == before
    if "EQX_ON_ERROR" not in os.environ:
        assert inner == "nan"


def test_a_users_own_equinox_setting_is_kept(monkeypatch):
    monkeypatch.setenv("EQX_ON_ERROR", "breakpoint")
    before = eqx_errors.EQX_ON_ERROR
    with checks_without_callbacks():
        assert eqx_errors.EQX_ON_ERROR == before


@pytest.mark.parametrize("name", ["pid", "proposed-revised"])
def test_a_run_traced_without_callbacks_still_flags_a_failure(name):
    # A horizon whose budget runs out: the failure comes back as a result code, not a
    # callback, and the metrics say so.
    plant = ej.ehs_preset("paper")
    c = ej.make_controller(name, plant)
    sim = ej.simulate(plant, c, t1=0.2, options=ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-9,
                                                                            atol=1e-9, max_steps=20)))
    assert sim.result == 2 and not sim.metrics["success"]
    assert np.isinf(sim.metrics["rms_error_steady"]) or not np.isfinite(sim.metrics["rms_error_steady"])


def test_a_saved_error_or_input_that_is_not_finite_fails_the_run():
    import diffrax
    import jax.numpy as jnp

    from ehsjax._loop._continuous import loop_code

    class Sol:
        result = diffrax.RESULTS.successful

    em = jnp.zeros((5, 2))
    assert int(loop_code(Sol(), em, ej.Options())) == 0
    assert int(loop_code(Sol(), em.at[3, 0].set(jnp.nan), ej.Options())) == 1
    assert int(loop_code(Sol(), em.at[2, 1].set(jnp.inf), ej.Options())) == 1


def test_one_loop_program_traces_the_vector_field_and_the_output_once(monkeypatch):
    import equinox as eqx
    import jax.numpy as jnp

    from ehsjax._loop import _continuous as C

    calls = {"field": 0, "output": 0}
    field, output = C.vector_field, C._error_and_u

    def counted_field(*a):
        calls["field"] += 1
        return field(*a)

    def counted_output(*a):
        calls["output"] += 1
        return output(*a)

    monkeypatch.setattr(C, "vector_field", counted_field)
    monkeypatch.setattr(C, "_error_and_u", counted_output)
    eqx.clear_caches()
    plant = ej.ehs_preset("paper")
    c = ej.make_controller("proposed-revised", plant)
    o = C.DEFAULT_OPTIONS
    ts = jnp.asarray(C.metric_grid(0.1, o.metric_dt))
    C._simulate_jit.lower(plant, c, plant.default_reference(), 0.1, ts, ts, o)
    eqx.clear_caches()
    # the stages, the step cap's Jacobian, the dense output and the adjoint's structure share one trace
    assert calls == {"field": 1, "output": 1}, calls
