import jax

import ehsjax  # noqa: F401  (turns on float64)

jax.config.update("jax_enable_x64", True)

import pytest


@pytest.fixture(scope="module")
def loop():
    """The paper's EHS under the PID: the loop of the scenario, falsification,
    robust-tuning and plant-box tests."""
    plant = ehsjax.make_plant("ehs", "paper")
    return plant, ehsjax.make_controller("pid", plant)


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow (.ci/run does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
