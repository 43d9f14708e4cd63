"""The scenario certificate (ehsjax/_batch/_scenario.py): reproducible, strict JSON, bad
input refused before anything runs, and `ehsjax certify --scenario`.

The runs use the PID on the EHS over short horizons (a few thousand steps each), so that
the file stays well under a minute on a 2-core CPU.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import SCENARIO_SPEC as SPEC
from helpers import SCENARIO_T1 as T1
from helpers import refused, strict_loads

import ehsjax
from ehsjax._app._cli import main
from ehsjax._batch import _scenario


def test_certificate_is_reproducible_and_strict_json(loop):
    plant, c = loop
    kw = dict(n_samples=4, epsilon=0.2, beta=0.2, t1=T1)
    a = ehsjax.scenario_certificate(plant, c, SPEC, seed=3, **kw)
    b = ehsjax.scenario_certificate(plant, c, SPEC, seed=3, **kw)
    other = ehsjax.scenario_certificate(plant, c, SPEC, seed=4, **kw)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
        assert not np.array_equal(a.params[k], other.params[k])
        lo, hi = a.box[k]
        assert np.all((a.params[k] >= lo) & (a.params[k] <= hi))
    np.testing.assert_array_equal(a.smallest, b.smallest)
    assert a.n_samples == 4 and a.n_violations == int(np.sum(a.smallest < 0))
    assert a.worst["smallest_margin"] == pytest.approx(float(a.smallest.min()))
    assert a.nominal["params"]["m"] == pytest.approx(0.327)
    doc = strict_loads(json.dumps(a.to_dict(), allow_nan=False))
    assert len(doc["samples"]) == 4 and doc["seed"] == 3
    assert doc["how"]["solver"]["method"] == ehsjax.DEFAULT_SOLVER.method


def test_tiny_e_max_gives_k_equal_to_n(loop):
    plant, c = loop
    cert = ehsjax.scenario_certificate(plant, c, ehsjax.Spec(e_max=1e-9, u_max=1e6), n_samples=4, epsilon=0.2,
                                       beta=0.2, t1=T1)
    assert cert.n_violations == cert.n_samples == 4
    assert cert.epsilon_bound == 1.0 and not cert.holds
    assert np.all(cert.margins["max_abs_error_steady"] < 0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(epsilon=0.0, beta=0.1), "epsilon"),
        (dict(epsilon=0.1, beta=1.0), "beta"),
        (dict(epsilon=0.1, beta=0.1, box={"m": (0.4, 0.3)}), "inverted"),
        (dict(epsilon=0.1, beta=0.1, params=("m", "zz")), "zz"),
        (dict(epsilon=0.1, beta=0.1, params=("m", "Kp")), "Kp"),
        (dict(epsilon=0.1, beta=0.1, params=("m",), box={"b1": (1.0, 2.0)}), "b1"),
        (dict(epsilon=0.1, beta=0.1, box={"m": (-1.0, 0.3)}), "parameter m"),
        (dict(epsilon=0.1, beta=0.1, spread=1.5), "spread"),
        (dict(epsilon=0.1, beta=0.1, n_samples=0), "n_samples"),
        (dict(epsilon=0.1, beta=0.1, seed=-1), "seed"),
    ],
)
def test_bad_inputs_raise_before_running(loop, monkeypatch, kwargs, word):
    plant, c = loop

    def no_run(*a, **k):
        raise AssertionError("ran before validating")

    monkeypatch.setattr(_scenario, "sweep", no_run)
    with pytest.raises(ValueError, match=word):
        ehsjax.scenario_certificate(plant, c, SPEC, t1=T1, **kwargs)


def test_cli_scenario_writes_strict_json(tmp_path, capsys):
    out = tmp_path / "cert.json"
    argv = ["certify", "--scenario", "--controller", "pid", "--samples", "4", "--t1", str(T1), "--e-max", "4e-3",
            "--u-max", "150", "--epsilon", "0.2", "--beta", "0.2", "--seed", "1", "--json", str(out)]
    assert main(argv) == 0
    doc = strict_loads(out.read_text())
    for key in ("n_samples", "n_violations", "epsilon", "beta", "statement", "worst", "samples", "how", "box",
                "seed", "preset"):
        assert key in doc, key
    assert doc["n_samples"] == 4 and len(doc["samples"]) == 4
    assert doc["how"]["solver"]["rtol"] == ehsjax.DEFAULT_SOLVER.rtol and doc["how"]["t1"] == T1
    assert set(doc["worst"]) >= {"params", "margins"}
    assert "violat" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--epsilon", "1.5"], "epsilon"),
        (["--beta", "0"], "beta"),
        (["--params", "m,zz"], "zz"),
        (["--e-max", "-1"], "e_max"),
        (["--u-max", "nan"], "u_max"),
        (["--samples", "0"], "n_samples"),
        (["--plot", "x.jpg"], "--plot"),
        (["--lambda0", "0.3"], "--lambda0"),
        (["--falsify-steps", "2"], "--falsify"),
    ],
)
def test_cli_scenario_bad_input_exit_2(tmp_path, capsys, extra, word):
    out = tmp_path / "c.json"
    argv = ["certify", "--scenario", "--controller", "pid", "--t1", str(T1), "--json", str(out)] + extra
    refused(capsys, argv, word)
    assert not out.exists()


def test_cli_scenario_checks_output_folder_first(tmp_path, capsys):
    bad = tmp_path / "missing" / "c.json"
    assert main(["certify", "--scenario", "--controller", "pid", "--json", str(bad)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["certify", "--epsilon", "0.1"]) == 2  # scenario options without --scenario
    assert "--scenario" in capsys.readouterr().err
