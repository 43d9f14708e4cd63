"""A plant and a controller of the user's own: the contracts, the design rule, every
tool and the command line on them (the example of docs/own-plant.md, executed)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._app._cli import main
from ehsjax.lowlevel import resolve

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"


def _example():
    spec = importlib.util.spec_from_file_location("pendulum", EXAMPLES / "pendulum.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


pendulum = _example()


def test_the_docs_example_is_a_valid_plant_and_the_rule_designs_every_controller():
    plant = pendulum.make_plant()
    ej.check_plant(plant)
    assert plant.parameter_names() == ("m", "l", "b")
    assert plant.state_labels() == ("theta [rad]", "omega [rad/s]")
    for kind in ej.DESIGN_KINDS:
        c = ej.design(plant, kind, bandwidth=20.0, reference=plant.default_reference())
        assert c.display_name() == f"{kind} (design rule)"
        assert all(np.isfinite(v) for k, v in c.gains().items() if k != "iota")
    c = ej.design(plant, "proposed", bandwidth=20.0)
    g = c.gains()
    # the rule as its docstring states it
    assert g["kappa1"] == g["kappa2"] == 20.0 and g["delta"] == 80.0
    assert g["omega1"] == 0.0 and g["gamma1"] == 0.0  # step 1 has no estimate
    assert g["omega2"] == pytest.approx(4.0) and g["l_coeff1"] == 2.0  # C(2, 1)
    assert g["l_coeff2"] == pytest.approx(1.0 / 1.0)  # C(2, 2) / g1


def test_the_docs_example_tracks_from_python_and_from_the_cli(tmp_path, monkeypatch, capsys):
    plant = pendulum.make_plant()
    c = pendulum.make_controller(plant)
    sim = ej.simulate(plant, c, t1=3.0)
    assert sim.result == 0 and sim.metrics["success"]
    assert sim.metrics["max_abs_error_steady"] < 5e-3  # rad, on a 0.5 rad reference
    monkeypatch.chdir(EXAMPLES)
    out = tmp_path / "run.npz"
    code = main(["simulate", "--plant-model", "pendulum:make_plant", "--controller", "pendulum:make_controller",
                 "--t1", "3", "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    with np.load(out, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        assert np.max(np.abs(f["x"][:, 0] - sim.x[:, 0])) < 1e-9
    assert meta["controller"] == "proposed (design rule)"
    sys.modules.pop("pendulum", None)


@pytest.mark.parametrize("argv, words", [
    (["--plant-model", "no_such_module_x:make"], ["cannot import", "no_such_module_x"]),
    (["--plant-model", "pendulum:nothing"], ["no attribute", "nothing"]),
    (["--plant-model", "pendulum:PD"], ["AbstractPlant"]),
    (["--plant-model", "pendulum:make_plant", "--preset", "paper"], ["--preset", "built-in"]),
    (["--plant-model", "pendulum:make_plant", "--controller", "pid"], ["rule-pid", "EHS"]),
    (["--plant-model", "pendulum:make_plant", "--controller", "pendulum:jnp"], ["AbstractController"]),
    (["--plant-model", "pendulum:make_plant", "--controller", "pendulum:make_plant"], ["calling it raised", "TypeError"]),
    (["--plant-model", "pendulum:make_plant", "--controller", "pendulum:make_pd", "--bandwidth", "5"],
     ["--bandwidth", "rule-*"]),
    (["--plant-model", "bogus"], ["unknown --plant-model", "bogus"]),
    (["--plant-model", "dc-motor-arm", "--preset", "paper-as-printed"], ["unknown --preset", "nominal"]),
])
def test_cli_refuses_bad_user_objects_before_computing(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(EXAMPLES)
    out = tmp_path / "o.npz"
    code = main(["simulate", *argv, "--t1", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()
    sys.modules.pop("pendulum", None)


def test_reproduce_refuses_another_plant_model(tmp_path, capsys):
    code = main(["reproduce", "--plant-model", "bogus", "--out", str(tmp_path / "r")])
    assert code == 2 and "plant-model" in capsys.readouterr().err


# ---- the contract refuses what it must, naming the method and the value ----------------
class _ZeroG(pendulum.Pendulum):
    def known_g(self, y, xhat):
        return jnp.stack([1.0, jnp.where(y > 1.0, 0.0, 1.0 / (self.m * self.l**2))])


class _WrongShape(pendulum.Pendulum):
    def dynamics(self, t, x, u):
        return jnp.zeros(3)


class _Narrow(pendulum.Pendulum):
    def operating_range(self):
        return jnp.array([0.1, -6.0]), jnp.array([1.5, 6.0])


def test_contract_violations_are_refused_with_the_method_named():
    with pytest.raises(ValueError, match=r"known_g gives g2 = 0"):
        ej.check_plant(_ZeroG())
    with pytest.raises(ValueError, match=r"dynamics\(t, x0, 0\) must return shape \(2,\)"):
        ej.check_plant(_WrongShape())
    with pytest.raises(ValueError, match="initial state"):
        ej.design(_Narrow(), "proposed", bandwidth=20.0)

    class Incomplete(ej.AbstractPlant):
        order = 2
        state_names = ("a", "b")

    with pytest.raises(TypeError, match="initial_state"):
        Incomplete()


def test_the_rule_refuses_bad_knobs_and_references():
    plant = pendulum.make_plant()
    with pytest.raises(ValueError, match="bandwidth"):
        ej.design(plant, "proposed", bandwidth=-1.0)
    with pytest.raises(ValueError, match="observer_bandwidth 10"):
        ej.design(plant, "proposed", bandwidth=20.0, observer_bandwidth=10.0)
    with pytest.raises(ValueError, match="faster than bandwidth"):
        ej.design(plant, "proposed", bandwidth=20.0, reference=ej.SineSumReference(0.0, [0.1], [2.0]))
    with pytest.raises(ValueError, match="outside the operating range"):
        ej.design(plant, "proposed", bandwidth=20.0, reference=ej.SineSumReference(1.4, [0.5], [0.1]))
    with pytest.raises(ValueError, match="unknown design kind"):
        ej.design(plant, "lqr", bandwidth=20.0)
    with pytest.raises(ValueError, match="outside the output's range"):
        ej.simulate(plant, pendulum.make_controller(plant), ej.SineSumReference(1.4, [0.5], [0.1]), t1=1.0)


def test_a_users_controller_has_inferred_gains_and_is_checked():
    pd = pendulum.PD()
    assert pd.gain_names() == ["Kp", "Kd"] and pd.display_name() == "PD"
    new = pd.with_gains({"Kp": 10.0})  # no __check_init__ of its own: still works
    assert float(new.Kp) == 10.0
    plant = pendulum.make_plant()
    ej.check_controller(pd, plant, plant.default_reference())

    class BadU(pendulum.PD):
        def __call__(self, t, x, state, plant, reference):
            return jnp.zeros(2), {}

    with pytest.raises(ValueError, match="scalar u"):
        ej.check_controller(BadU(), plant, plant.default_reference())


def test_array_parameters_and_digit_ending_gains_are_addressable():
    chain = ej.ChainPlant([1.0, 2.0, 3.0])
    spec = resolve(chain, ej.design(chain, "bsc", bandwidth=5.0), ["g1", "d3"])
    assert [(a.name, a.owner) for a in spec] == [("g1", "plant"), ("d3", "plant")]
    gs = jax.vmap(lambda v: chain.set_parameter("g2", v).g)(jnp.array([4.0, 5.0]))
    np.testing.assert_array_equal(np.asarray(gs), [[1.0, 4.0, 3.0], [1.0, 5.0, 3.0]])
    assert chain.replace(g1=2.0).parameters()["g1"] == 2.0
    with pytest.raises(ValueError, match="must be > 0"):
        chain.replace(g1=-1.0)
    c = ej.make_controller("proposed-revised")
    assert float(c.with_gains({"theta02": 12.0}).theta0[1]) == 12.0


@pytest.mark.slow
@pytest.mark.parametrize("model", ["pendulum", "flexible-joint", "dc-motor-arm", "friction-mass"])
def test_every_tool_on_every_example_plant(model):
    plant = pendulum.make_plant() if model == "pendulum" else ej.make_plant(model)
    c = ej.make_controller("rule-proposed", plant, bandwidth=20.0 if model == "pendulum" else None)
    names = list(plant.uncertain_parameters())[:2]
    base = plant.parameters()
    sw = ej.sweep(plant, c, {names[0]: np.array([0.9, 1.1]) * base[names[0]],
                             "kappa2": np.array([0.9, 1.1]) * c.gains()["kappa2"]}, t1=1.0)
    assert sw.result.shape == (2,)
    tr = ej.tune(plant, c, t1=0.5, steps=2)
    assert all(np.isfinite(v) for v in tr.best_gains.values())
    mc = ej.montecarlo(plant, c, samples=2, t1=1.0)
    assert mc.table["samples"] == 2
    sc = ej.scenario_certificate(plant, c, ej.Spec(1.0, 1e9), n_samples=2, epsilon=0.9, beta=0.5, t1=1.0)
    assert sc.n_samples == 2
    ss = ej.simulate_sampled(plant, c, t1=0.5, Ts=1e-3)
    assert ss.result in ej.RESULT_CODES
    cert = ej.certify(c, plant)
    assert cert is not None
    if model == "pendulum":  # a controller of the user's own is swept and tuned by its inferred gains
        pd = pendulum.PD()
        assert ej.sweep(plant, pd, {"Kp": np.array([20.0, 40.0])}, t1=1.0).result.tolist() == [0, 0]
        tuned = ej.tune(plant, pd, ["Kp", "Kd"], t1=0.5, steps=2)
        assert set(tuned.best_gains) >= {"Kp", "Kd"}


@pytest.mark.slow
def test_every_command_on_the_docs_example(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(EXAMPLES)
    plant = ["--plant-model", "pendulum:make_plant", "--quiet"]
    runs = [
        ["sweep", *plant, "--param", "b=0.05:0.2:2", "--param", "kappa2=10:40:2", "--t1", "1",
         "--out", str(tmp_path / "s.npz")],
        ["tune", *plant, "--steps", "2", "--t1", "0.5", "--out", str(tmp_path / "t.json")],
        ["montecarlo", *plant, "--samples", "2", "--t1", "1", "--out", str(tmp_path / "m.npz")],
        ["certify", *plant, "--out", str(tmp_path / "c.json")],
        ["certify", *plant, "--scenario", "--samples", "2", "--t1", "1", "--e-max", "0.01", "--u-max", "50",
         "--out", str(tmp_path / "sc.json")],
    ]
    for argv in runs:
        code = main(argv)
        out = capsys.readouterr()
        assert code == 0, (argv, out.err)
        assert Path(argv[-1]).exists()
    sys.modules.pop("pendulum", None)
