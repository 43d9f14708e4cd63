import jax

import ehsjax  # noqa: F401  (turns on float64)

jax.config.update("jax_enable_x64", True)

import pytest


@pytest.fixture(scope="module")
def plant():
    """The paper's EHS (`ehs_preset("paper")`)."""
    return ehsjax.ehs_preset("paper")


@pytest.fixture(scope="module")
def loop():
    """The paper's EHS under the PID: the loop of the scenario, falsification,
    robust-tuning and plant-box tests."""
    plant = ehsjax.make_plant("ehs", "paper")
    return plant, ehsjax.make_controller("pid", plant)


@pytest.fixture(scope="session")
def digital_run():
    """proposed-revised on the paper's EHS, sampled with a one-sample delay, Gaussian
    noise, a quantiser and an input limit: `(controller, SampledSimulation)`."""
    from helpers import DIGITAL_BITS as BITS
    from helpers import DIGITAL_LIM as LIM
    from helpers import DIGITAL_TS as TS
    from helpers import PAPER_PLANT as PLANT

    from ehsjax._loop._sampled import simulate_sampled

    c = ehsjax.make_controller("proposed-revised", PLANT)
    s = simulate_sampled(PLANT, c, None, 0.05, TS, controller_update="zoh", delay=1, bits=BITS, y_range=(0.0, 0.5),
                         noise=2e-5, noise_model="gaussian", seed=3, u_limit=LIM)
    return c, s


@pytest.fixture(scope="session")
def basic():
    """The cheap results (a short simulation, a 2-configuration sweep, a certificate)."""
    import numpy as np
    from helpers import RESULTS_T1 as T1

    plant = ehsjax.ehs_preset("paper")
    c = ehsjax.make_controller("pid", plant)
    return {
        "Simulation": ehsjax.simulate(plant, c, t1=T1),
        "SweepResult": ehsjax.sweep(plant, c, {"Kp": np.array([300.0, 600.0]), "Ki": np.array([5e3, 9e3])}, t1=T1),
        "Certificate": ehsjax.certify(ehsjax.make_controller("proposed-revised", plant), plant),
    }


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow (.ci/run does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
