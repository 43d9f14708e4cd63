"""tolerance_search (ehsjax/_batch/_tolerance.py): the loosest candidate rtol whose runs
stay within `within` of the tight reference on every checked member, checked here
against runs made independently of it; bad input refused before anything runs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ehsjax as ej

T1 = 0.2


@pytest.fixture(scope="module")
def pid():
    plant = ej.ehs_preset("paper")
    return plant, ej.make_controller("pid", plant)


def _distance(plant, controller, options):
    sim = ej.simulate(plant, controller, t1=T1, options=options, save_dt=T1)
    ref = ej.simulate(plant, controller, t1=T1, options=dataclasses.replace(options, solver=ej.REFERENCE_SOLVER),
                      save_dt=T1)
    assert sim.result == 0 and ref.result == 0
    return float(np.max(np.abs(np.asarray(sim.error_metric) - np.asarray(ref.error_metric))))


def test_the_answer_is_the_loosest_candidate_within_the_bound(pid):
    plant, c = pid
    within = 1e-8
    out = ej.tolerance_search(plant, c, t1=T1, within=within, rtols=(1e-9, 1e-5))
    loose = dataclasses.replace(ej.DEFAULT_OPTIONS, solver=dataclasses.replace(ej.DEFAULT_SOLVER, rtol=1e-5, atol=1e-5))
    d_loose = _distance(plant, c, loose)
    assert d_loose > within  # the loose candidate really misses: the search must not stop there
    assert out["rtol"] == 1e-9 and out["options"].solver.rtol == out["options"].solver.atol == 1e-9
    assert _distance(plant, c, out["options"]) <= within
    (first, second) = out["rows"]
    assert first["rtol"] == 1e-5 and not first["pass"] and first["max_abs_e_minus_e_ref"] == pytest.approx(d_loose)
    assert second["rtol"] == 1e-9 and second["pass"]
    assert [s["rtol"] for s in out["steps"]] == [1e-5, 1e-9] and out["steps"][0]["median_steps"] < out["steps"][1][
        "median_steps"]
    assert out["members"] == ["as given"] and out["unchecked"] == []
    assert out["references"][0]["used"]["solver"] == ej.REFERENCE_SOLVER.text()


def test_no_candidate_within_a_bound_too_tight_gives_none(pid):
    plant, c = pid
    out = ej.tolerance_search(plant, c, t1=T1, within=1e-16, rtols=(1e-5,))
    assert out["rtol"] is None and out["options"] is None and out["solver"] is None
    assert len(out["rows"]) == 1 and not out["rows"][0]["pass"]


def test_members_of_a_batch_are_checked_with_their_own_values(pid):
    plant, c = pid
    params = {"Kp": np.array([300.0, 450.0, 600.0, 750.0]), "m": np.array([3.0, 4.0, 5.0, 6.0])}
    out = ej.tolerance_search(plant, c, t1=T1, params=params, members=2, seed=1, rtols=(1e-9,), within=1e-6)
    assert len(out["members"]) == 3 and out["members"][0] == "as given"
    picked = [int(m.split(":")[0].split()[-1]) for m in out["members"][1:]]
    assert len(set(picked)) == 2 and all(0 <= i < 4 for i in picked)
    rows = {r["member"]: r for r in out["rows"]}
    for label, i in zip(out["members"][1:], picked, strict=True):
        p = plant.replace(m=float(params["m"][i]))
        k = c.with_gains({"Kp": float(params["Kp"][i])})
        assert rows[label]["max_abs_e_minus_e_ref"] == pytest.approx(_distance(p, k, out["options"]), rel=1e-6,
                                                                     abs=1e-15)
    assert out["rtol"] == 1e-9


@pytest.mark.parametrize("kwargs, words", [
    ({"within": 0.0}, "within"),
    ({"within": float("nan")}, "within"),
    ({"rtols": ()}, "at least one"),
    ({"rtols": (1e-6, -1.0)}, "candidate rtol"),
    ({"rtols": "1e-6"}, "rtols"),
    ({"members": -1}, "members"),
    ({"params": {"Kq": np.ones(3)}}, "Kq"),
    ({"params": {"Kp": np.ones(3), "Ki": np.ones(2)}}, "same number"),
    ({"params": {"Kp": np.array([1.0, np.nan])}}, "non-finite"),
    ({"options": ej.Options(solver=ej.Solver("dopri8", dt=1e-5))}, "adaptive"),
    ({"t1": -1.0}, "-1"),
])
def test_bad_input_is_refused_naming_it(pid, kwargs, words):
    plant, c = pid
    with pytest.raises(ValueError, match=words):
        ej.tolerance_search(plant, c, **kwargs)


# ---- ehsjax sweep --tolerance-search -----------------------------------------------------------
def test_the_sweep_command_sweeps_at_the_tolerance_found_and_records_it(tmp_path, capsys):
    from ehsjax._app._cli import main

    out = tmp_path / "s.npz"
    argv = ["sweep", "--controller", "pid", "--param", "Kp=300:600:3", "--t1", str(T1), "--tolerance-search",
            "--within", "1e-8", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    res = ej.load(out)
    found = res.meta["tolerance_search"]
    assert found["rtol"] in (1e-6, 1e-7, 1e-8, 1e-9) and found["within"] == 1e-8 and len(found["members"]) == 4
    assert res.meta["solver"]["rtol"] == res.meta["solver"]["atol"] == found["rtol"]
    assert f"tolerance search: rtol = atol = {found['rtol']:g} keeps every checked run within 1e-08 m" in text
    assert "the tolerance search runs first and is not in that estimate" in text
    assert all(r["pass"] for r in found["rows"] if r["rtol"] == found["rtol"])
    for tried in found["steps"]:  # every looser candidate tried had a checked run outside the bound
        if tried["rtol"] > found["rtol"]:
            assert any(not r["pass"] for r in found["rows"] if r["rtol"] == tried["rtol"])


@pytest.mark.parametrize("extra, named", [
    (["--rtol", "1e-6"], "--rtol"),
    (["--dt", "1e-5"], "--dt"),
    (["--within", "-1"], "--within"),
    (["--within", "nan"], "--within"),
    (["--sample-period", "1e-3"], "--sample-period"),
])
def test_the_sweep_command_refuses_what_the_search_excludes(tmp_path, capsys, extra, named):
    from ehsjax._app._cli import main

    argv = ["sweep", "--controller", "pid", "--param", "Kp=300:600:2", "--t1", str(T1), "--tolerance-search",
            *extra, "--out", str(tmp_path / "s.npz")]
    assert main(argv) == 2
    assert named in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
