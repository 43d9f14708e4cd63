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


def test_one_box_builder_and_its_default_lists(loop):
    from ehsjax._batch._box import default_parameters, parameter_box
    from ehsjax._batch._generalise import PERTURBED
    from ehsjax._plant import dc_motor_arm_preset

    plant, _ = loop
    # Monte Carlo draws the plant's own list; the scenario certificate and the
    # generalisation check keep their published lists on the EHS models.
    assert tuple(parameter_box(plant, 0.2)) == plant.uncertain_parameters() == tuple(ehsjax.MC_PARAMETERS)
    assert _scenario.default_scenario_parameters(plant) == _scenario.SCENARIO_PARAMETERS
    assert default_parameters(plant, PERTURBED) == PERTURBED
    arm = dc_motor_arm_preset()
    assert not set(_scenario.SCENARIO_PARAMETERS) <= set(arm.parameter_names())
    assert _scenario.default_scenario_parameters(arm) == default_parameters(arm, PERTURBED) == tuple(
        arm.uncertain_parameters())
    box = parameter_box(plant, 0.2, ("m", "b1"), {"b1": (40.0, 60.0)})
    assert box == {"m": pytest.approx((0.327 * 0.8, 0.327 * 1.2)), "b1": (40.0, 60.0)}
    for names, over, word in [(("m", "m"), None, "repeated"), ((), None, "at least one"),
                              (("m",), {"b1": (1.0, 2.0)}, "b1"), (("m",), {"m": (0.4, 0.3)}, "inverted"),
                              (("m",), {"m": (0.3, math.inf)}, "finite"), (("m",), {"m": "ab"}, "pair")]:
        with pytest.raises(ValueError, match=word):
            parameter_box(plant, 0.2, names, over)
