"""The command line (ehsjax/_app/_cli): outputs, bad input -> exit code 2 before anything is
compiled, and one grammar (version, help, defaults, deprecated flags) for every command."""

import json

import numpy as np
import pytest
from helpers import refused, write_file

import ehsjax as ej
from ehsjax._app._cli import main
from ehsjax._loop._options import DEFAULT_SOLVER
from ehsjax.app import run_reproduce


def test_simulate_writes_the_documented_npz(tmp_path, capsys):
    out = tmp_path / "pid.npz"
    assert main(["simulate", "--controller", "pid", "--preset", "paper", "--t1", "0.3", "--out", str(out)]) == 0
    d = np.load(out)
    for key in ("t", "x", "u", "x1d", "meta"):
        assert key in d
    assert d["x"].shape == (d["t"].shape[0], 4)
    meta = json.loads(str(d["meta"]))
    for key in ("preset", "plant_parameters", "x0", "controller", "gains", "solver", "metrics"):
        assert key in meta
    for sym in ("L", "A1", "A2", "m", "b1", "b2", "b3", "Fext", "beta", "V10", "V20", "kt", "Ps", "Pt", "Ct"):
        assert sym in meta["plant_parameters"]
    printed = capsys.readouterr().out
    assert "max_abs_error_steady" in printed and f"solver {DEFAULT_SOLVER.method}" in printed


def test_simulate_proposed_saves_estimates(tmp_path):
    out = tmp_path / "p.npz"
    assert main(["simulate", "--controller", "proposed-revised", "--t1", "0.05", "--out", str(out)]) == 0
    d = np.load(out)
    for key in ("xhat", "theta_hat", "phi_hat", "positive_part", "f2_true", "f3_true", "lumped_true"):
        assert key in d, key
    assert d["xhat"].shape == (d["t"].shape[0], 3)


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--preset", "nope"], "nope"),
        (["--controller", "lqr"], "lqr"),
        (["--t1", "0"], "t1"),
        (["--t1", "-2"], "t1"),
    ],
)
def test_bad_simulate_input_exit_2(tmp_path, capsys, extra, word):
    out = tmp_path / "x.npz"
    argv = ["simulate", "--controller", "pid", "--t1", "0.2", "--out", str(out)] + extra
    refused(capsys, argv, word)
    assert not out.exists()


def test_bad_files_exit_2(tmp_path, capsys):
    out = tmp_path / "x.npz"
    cases = [
        ("--gains", write_file(tmp_path, "g1.json", '{"kappa9": 1.0}'), "kappa9"),
        ("--gains", write_file(tmp_path, "g2.json", '{"Kp": "big"}'), "Kp"),
        ("--gains", write_file(tmp_path, "g3.json", "{not json"), "JSON"),
        ("--plant", write_file(tmp_path, "p1.json", '{"m": 0.0}'), "m"),
        ("--plant", write_file(tmp_path, "p2.json", '{"beta": -1}'), "beta"),
        ("--plant", write_file(tmp_path, "p3.json", '{"mass": 1}'), "mass"),
        ("--reference", write_file(tmp_path, "r.json", '{"offset": 0.2, "sines": []}'), "sines"),
        ("--gains", str(tmp_path / "missing.json"), "does not exist"),
    ]
    for flag, path, word in cases:
        assert main(["simulate", "--controller", "pid", "--t1", "0.2", flag, path, "--out", str(out)]) == 2
        assert word in capsys.readouterr().err, (flag, path)
        assert not out.exists()


def test_bad_iota_in_gains(tmp_path, capsys):
    g = write_file(tmp_path, "g.json", '{"iota": "2/3"}')
    assert main(["simulate", "--controller", "bsc", "--t1", "0.1", "--gains", g, "--out", str(tmp_path / "o.npz")]) == 2
    assert "iota" in capsys.readouterr().err


def test_sweep_and_certify_bad_input(tmp_path, capsys):
    assert main(["sweep", "--controller", "pid", "--param", "Kp=10:1:3", "--out", str(tmp_path / "s.npz")]) == 2
    assert "inverted" in capsys.readouterr().err
    assert main(["sweep", "--controller", "pid", "--param", "nope=1:2:2", "--out", str(tmp_path / "s.npz")]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["certify", "--controller", "pid"]) == 2


def test_certify_json(tmp_path):
    out = tmp_path / "c.json"
    assert main(["certify", "--preset", "paper", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for key in ("hurwitz", "conditions", "observer_margin_identity_Q", "observer_margin_best_Q", "Gamma1",
                "Gamma2", "C", "Tc_bound", "W_bound", "assumptions"):
        assert key in d
    obs = [c for c in d["conditions"] if c["name"] == "observer"]
    assert len(obs) == 1 and obs[0]["holds"] is False and obs[0]["margin"] < 0


def _no_temp_files(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".") or p.name.startswith("tmp")]


def test_failed_run_writes_strict_json_with_the_umask(tmp_path, capsys):
    """A run that leaves the stroke (a 2 kN load): inf metrics are written as null, with
    a note naming them; files get the umask's permissions; no temporary file is left."""
    import os
    import stat

    p = write_file(tmp_path, "p.json", '{"Fext": 2000.0}')
    out = tmp_path / "f.npz"
    old = os.umask(0o022)
    try:
        assert main(["simulate", "--controller", "pid", "--plant", p, "--t1", "0.3", "--out", str(out)]) == 0
        metrics = run_reproduce(tmp_path / "rep", t1=0.3, plant_overrides={"Fext": 2000.0}, controllers=("pid",),
                                figures=False, log=lambda *a: None)
    finally:
        os.umask(old)
    meta_text = str(np.load(out)["meta"])
    assert "Infinity" not in meta_text and "NaN" not in meta_text
    meta = json.loads(meta_text)
    assert meta["result"] != 0 and meta["metrics"]["rms_error_steady"] is None
    assert "metrics.rms_error_steady" in meta["notes"][0]
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert metrics["controllers"]["pid"]["result"] != "success"
    text = (tmp_path / "rep" / "metrics.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    doc = json.loads(text)
    assert doc["controllers"]["pid"]["rms_error_steady"] is None
    assert any("controllers.pid.rms_error_steady" in n for n in doc["notes"])
    assert stat.S_IMODE((tmp_path / "rep" / "metrics.json").stat().st_mode) == 0o644
    assert _no_temp_files(tmp_path) == [] and _no_temp_files(tmp_path / "rep") == []


def test_reproduce_runs_controllers_at_once_with_the_same_results(tmp_path):
    """Runs that overlap (two at a time) give the metrics of runs one at a time; every
    figure is written (the per-design ones drawn while the other run goes on), as a
    whole PNG, with no temporary file left."""
    names = ("pid", "proposed-revised")
    both = run_reproduce(tmp_path / "both", t1=0.3, controllers=names, concurrency=2, log=lambda *a: None)
    alone = run_reproduce(tmp_path / "alone", t1=0.3, controllers=names, concurrency=1, figures=False,
                          log=lambda *a: None)
    assert both["runs_at_a_time"] == 2 and alone["runs_at_a_time"] == 1
    assert both["controllers"] == alone["controllers"]
    assert list(both["controllers"]) == ["pid", "proposed_revised"]
    pngs = sorted(p.name for p in (tmp_path / "both").glob("*.png"))
    assert pngs == sorted(["fig2_tracking.png", "fig3_velocity.png", "fig4_load_force.png", "fig5_control.png"]
                          + [f"fig{k}_{n}_proposed_revised.png" for k, n in
                             ((6, "estimates"), (7, "theta"), (8, "positive_part"), (9, "approximation"))])
    for p in (tmp_path / "both").glob("*.png"):
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[-8:-4] == b"IEND"
    assert not list((tmp_path / "alone").glob("*.png"))
    assert _no_temp_files(tmp_path / "both") == []


# ---- one CLI grammar ----------------------------------------------------------------------------
def test_cli_version_help_defaults_and_deprecated_flags(capsys):
    from ehsjax._app._cli import build_parser, main

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("ehsjax ")
    parser = build_parser()
    sub = {a.dest: a for a in parser._actions}["command"].choices
    for name, p in sub.items():
        text = p.format_help()
        assert "--quiet" in text and "--out" in text, name
    tune_help = sub["tune"].format_help()
    import inspect

    api = inspect.signature(ej.tune).parameters
    args = sub["tune"].parse_args(["--out", "x.json"])
    assert args.steps == api["steps"].default and args.learning_rate == api["learning_rate"].default
    assert "--learning-rate" in tune_help and "(default: 0.05)" in tune_help and "--lr " not in tune_help
    assert "horizon [s]" in sub["sweep"].format_help() and "(default: 2.0)" in sub["sweep"].format_help()
    old = sub["tune"].parse_args(["--out", "x.json", "--lr", "0.2"])
    assert old.learning_rate == 0.2 and "--lr is deprecated" in capsys.readouterr().err
    c = sub["certify"].parse_args(["--json", "c.json"])
    assert c.json == "c.json" and "--json is deprecated" in capsys.readouterr().err
    assert sub["certify"].parse_args(["--out", "c.json"]).json == "c.json"


def test_flags_that_do_not_apply_are_refused(tmp_path, capsys):
    from ehsjax._app._cli import main

    assert main(["reproduce", "--plant-model", "ehs-valve", "--out", str(tmp_path / "rep")]) == 2
    assert "--plant-model does not apply to reproduce" in capsys.readouterr().err
    assert not (tmp_path / "rep").exists()


def test_the_simulate_file_is_an_ehsjax_result(tmp_path):
    from ehsjax._app._cli import main

    out = tmp_path / "pid.npz"
    assert main(["simulate", "--controller", "pid", "--t1", "0.1", "--quiet", "--out", str(out)]) == 0
    sim = ej.load(out)
    assert isinstance(sim, ej.Simulation) and sim.result == 0 and "settling_time" in sim.metrics
    assert "meta" in np.load(out).files


# ---- the sampled-loop flags of sweep and montecarlo ---------------------------------------------
@pytest.mark.parametrize("extra, named", [
    (["--sample-period", "0"], "--sample-period"),
    (["--sample-period", "1.0"], "--sample-period"),
    (["--sample-period", "1e-3", "--bits", "40"], "--bits"),
    (["--sample-period", "1e-3", "--delay", "2"], "delay=2"),
    (["--sample-period", "1e-3", "--method", "rk4"], "method='rk4'"),
    (["--sample-period", "1e-3", "--bits", "16", "--y-range", "0.3,0.4"], "does not contain the reference"),
    (["--sample-period", "1e-3", "--y-range", "0,0.5"], "--bits"),
    (["--sample-period", "1e-3", "--noise", "-1"], "--noise"),
    (["--sample-period", "1e-3", "--noise-model", "pink"], "noise_model='pink'"),
    (["--sample-period", "1e-3", "--u-limit", "0"], "--u-limit"),
    (["--sample-period", "1e-3", "--interval-steps", "0"], "--interval-steps"),
    (["--delay", "1"], "--sample-period"),
])
@pytest.mark.parametrize("command", ["sweep", "montecarlo"])
def test_cli_sampled_flags_refuse_bad_input_with_exit_2_and_no_file(tmp_path, capsys, command, extra, named):
    from ehsjax._app._cli import main

    out = tmp_path / "r.npz"
    base = (["sweep", "--controller", "pid", "--param", "Kp=300:500:2", "--t1", "0.3"] if command == "sweep" else
            ["montecarlo", "--controller", "pid", "--samples", "2", "--t1", "0.3"])
    assert main(base + extra + ["--out", str(out), "--yes"]) == 2
    assert named in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
