"""The plant box (ehsjax/_batch/_box.py): one spread check on the open interval (0, 1)
for every caller, one builder and its default parameter lists."""

import math

import pytest
from helpers import SCENARIO_SPEC as SPEC
from helpers import SCENARIO_T1 as T1

import ehsjax
from ehsjax._app._cli import main
from ehsjax._batch import _scenario


def test_spread_is_one_check_on_the_open_interval(loop):
    # Monte Carlo refused 0 and the scenario box accepted it; both now refuse it (a box of
    # zero width holds only the nominal plant) and 1 (a parameter would reach 0).
    from ehsjax._batch._box import parameter_box
    from ehsjax._batch._montecarlo import check_montecarlo

    plant, c = loop
    for bad in (0.0, 1.0, -0.1, 1.5, float("nan"), True, "0.2"):
        for call in (lambda: parameter_box(plant, bad), lambda: check_montecarlo(4, bad),
                     lambda: ehsjax.scenario_certificate(plant, c, SPEC, epsilon=0.1, beta=0.1, spread=bad),
                     lambda: ehsjax.evaluate_generalisation(plant, c, c, T1, spread=bad)):
            with pytest.raises(ValueError, match=r"spread must be a number in \(0, 1\)"):
                call()
    assert parameter_box(plant, 0.5, ("m",)) == {"m": (0.327 * 0.5, 0.327 * 1.5)}


@pytest.mark.parametrize("argv", [["montecarlo", "--samples", "2", "--out", "x.npz"],
                                  ["certify", "--scenario", "--out", "x.json"]])
def test_cli_spread_zero_is_refused_by_both_commands(tmp_path, capsys, argv):
    argv = [a if not a.startswith("x.") else str(tmp_path / a) for a in argv]
    assert main(argv + ["--controller", "pid", "--spread", "0"]) == 2
    assert "spread must be a number in (0, 1)" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _generalisation_perturbs(monkeypatch, plant, c):
    # The plants evaluate_generalisation perturbs, read off the batch it hands to sweep
    # (the simulations before it are replaced by a stand-in: only the list is checked).
    from types import SimpleNamespace

    from ehsjax._batch import _generalise

    class Seen(Exception):
        pass

    seen = {}
    fake = SimpleNamespace(metrics={"rms_error_steady": 1.0}, meta={"steady_window": (0.0, 1.0)})
    monkeypatch.setattr(_generalise, "simulate", lambda *a, **k: fake)

    def record(plant, controller, params, *a, **k):
        seen.update(params)
        raise Seen

    monkeypatch.setattr(_generalise, "sweep", record)
    with pytest.raises(Seen):
        _generalise.evaluate_generalisation(plant, c, c, T1)
    return tuple(seen)


def test_one_box_builder_and_one_default_list(loop, monkeypatch):
    # Every tool that draws or perturbs plants defaults to the plant's own
    # uncertain_parameters(); the lists of published studies are named constants.
    from ehsjax._batch._box import parameter_box
    from ehsjax._batch._falsify import _search_box
    from ehsjax._plant import dc_motor_arm_preset

    plant, c = loop
    arm = dc_motor_arm_preset()
    arm_c = ehsjax.make_controller("rule-pid", arm)
    for p, ctrl in ((plant, c), (arm, arm_c)):
        own = tuple(p.uncertain_parameters())
        assert tuple(parameter_box(p, 0.2)) == own
        box = _scenario.check_scenario_inputs(p, ctrl, SPEC, 0.1, 0.1, None, 0, None, 0.2, None)[-1]
        assert tuple(box) == own
        assert tuple(_search_box(p, None, None, None, 0.2)) == own
        assert _generalisation_perturbs(monkeypatch, p, ctrl) == own
    assert plant.uncertain_parameters() == tuple(ehsjax.MC_PARAMETERS)
    assert set(ehsjax.SCENARIO_PARAMETERS) != set(ehsjax.MC_PARAMETERS)  # the published lists differ
    box = _scenario.check_scenario_inputs(plant, c, SPEC, 0.1, 0.1, None, 0, ehsjax.SCENARIO_PARAMETERS, 0.2, None)[-1]
    assert tuple(box) == ehsjax.SCENARIO_PARAMETERS
    box = parameter_box(plant, 0.2, ("m", "b1"), {"b1": (40.0, 60.0)})
    assert box == {"m": pytest.approx((0.327 * 0.8, 0.327 * 1.2)), "b1": (40.0, 60.0)}
    for names, over, word in [(("m", "m"), None, "repeated"), ((), None, "at least one"),
                              (("m",), {"b1": (1.0, 2.0)}, "b1"), (("m",), {"m": (0.4, 0.3)}, "inverted"),
                              (("m",), {"m": (0.3, math.inf)}, "finite"), (("m",), {"m": "ab"}, "pair")]:
        with pytest.raises(ValueError, match=word):
            parameter_box(plant, 0.2, names, over)
