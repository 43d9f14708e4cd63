"""One checked request per command (ehsjax/_app/_cli): `<command>_request(args)` is the
only code that reads the parsed arguments, and returns a frozen request of resolved,
validated inputs; the execution below it takes the request, never `args`. Also tune's
`--perturb` and certify --scenario's default box."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import types
from pathlib import Path

import diffrax
import pytest
from helpers import listing, refused

import ehsjax as ej
from ehsjax._app._cli import (
    COMMANDS,
    _certify,
    _common,
    _grammar,
    _montecarlo,
    _reproduce,
    _sample_rate,
    _simulate,
    _sweep,
    _tune,
    build_parser,
)
from ehsjax._app._cli._common import CommonInputs
from ehsjax._loop._options import DEFAULT_OPTIONS

# command -> (module, its request builder, the request classes it returns)
BUILDERS = {
    "simulate": (_simulate, "simulate_request", ("SimulateRequest",)),
    "reproduce": (_reproduce, "reproduce_request", ("ReproduceRequest",)),
    "sweep": (_sweep, "sweep_request", ("SweepRequest",)),
    "certify": (_certify, "certify_request", ("CertifyRequest", "ScenarioRequest")),
    "tune": (_tune, "tune_request", ("TuneRequest",)),
    "montecarlo": (_montecarlo, "montecarlo_request", ("MontecarloRequest",)),
    "sample-rate": (_sample_rate, "sample_rate_request", ("SampleRateRequest",)),
}


def _parse(argv):
    return build_parser().parse_args(argv)


def _functions(module) -> dict[str, ast.FunctionDef]:
    tree = ast.parse(Path(module.__file__).read_text())
    return {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}


def _reads_args(fn: ast.FunctionDef) -> bool:
    return any(isinstance(n, ast.Name) and n.id == "args" for n in ast.walk(fn))


def test_every_command_has_a_builder():
    assert set(BUILDERS) == set(COMMANDS)
    for command, (module, builder, classes) in BUILDERS.items():
        assert COMMANDS[command] is module
        assert callable(getattr(module, builder)), command
        for cls in classes:
            assert dataclasses.is_dataclass(getattr(module, cls)), cls
            assert getattr(module, cls).__dataclass_params__.frozen, cls


# Functions that read `args` without being part of a request: the parser's and `main`'s.
PARSING = {"add_arguments", "add_common", "add_solver", "add_yes", "add_resume", "add_sampled_loop", "add_quiet",
           "apply_quiet", "main", "build_parser"}


def _package_functions() -> dict[str, ast.FunctionDef]:
    """Every module-level function of the command line, by name (`run`, `_execute`, ... once
    per module: only the builders' helpers, whose names are unique, are followed across modules)."""
    out = {}
    for module in [m for m, _, _ in BUILDERS.values()] + [_common, _grammar]:
        out.update({f"{module.__name__}.{k}": v for k, v in _functions(module).items()})
    return out


def _reachable_across(functions, start: str) -> set[str]:
    """`start` and the command line's functions it calls, directly or through others
    (a call by a bare name goes to that module's function, else to the one helper of that name)."""
    by_name = {}
    for key in functions:
        by_name.setdefault(key.rsplit(".", 1)[1], []).append(key)
    seen, todo = set(), [start]
    while todo:
        key = todo.pop()
        if key in seen:
            continue
        seen.add(key)
        module = key.rsplit(".", 1)[0]
        for n in ast.walk(functions[key]):
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in by_name:
                own = f"{module}.{n.func.id}"
                todo += [own] if own in functions else (by_name[n.func.id] if len(by_name[n.func.id]) == 1 else [])
    return seen


def test_only_the_builders_read_args():
    """Every function of the command line that reads `args` is part of a request builder
    (or of the parser); `run` hands `args` to its builder only; nothing the execution
    reaches reads it."""
    functions = _package_functions()
    builders = set()
    for module, builder, _ in BUILDERS.values():
        builders |= _reachable_across(functions, f"{module.__name__}.{builder}")
    readers = {key for key, fn in functions.items() if _reads_args(fn)}
    runs = {f"{m.__name__}.run" for m, _, _ in BUILDERS.values()}
    stray = {k for k in readers - builders - runs if k.rsplit(".", 1)[1] not in PARSING}
    assert not stray, stray
    for module, builder, _ in BUILDERS.values():
        run = functions[f"{module.__name__}.run"]
        arg_calls = [n for n in ast.walk(run) if isinstance(n, ast.Call)
                     and any(isinstance(a, ast.Name) and a.id == "args" for a in n.args)]
        assert [c.func.id for c in arg_calls] == [builder], module.__name__
        executors = [k for k in functions if k.startswith(f"{module.__name__}._execute")]
        assert executors, module.__name__
        below = set().union(*(_reachable_across(functions, e) for e in executors))
        assert not (below & readers), below & readers
        # and the execution never builds (part of) a request again
        assert not [k for k in below if k.endswith("_request") or k.endswith(".loop_inputs")], below


@pytest.mark.parametrize("command", list(BUILDERS))
def test_execute_takes_the_request_not_args(command):
    module, _, classes = BUILDERS[command]
    for name, fn in vars(module).items():
        if name.startswith("_execute") and inspect.isfunction(fn):
            params = list(inspect.signature(fn).parameters.values())
            assert [p.name for p in params] == ["req"], (command, name)
            assert params[0].annotation in classes, (command, name, params[0].annotation)


def test_simulate_request_resolves_names_and_leaves_args_as_parsed(tmp_path):
    args = _parse(["simulate", "--t1", "0.3", "--out", str(tmp_path / "o.npz")])
    req = _simulate.simulate_request(args)
    assert isinstance(req.common, CommonInputs)
    assert req.common.controller_name == "proposed-revised" and req.common.preset == "paper"
    assert isinstance(req.common.controller, ej.Proposed)
    assert req.common.t1 == 0.3 and req.common.options == DEFAULT_OPTIONS
    assert req.out == str(tmp_path / "o.npz") and req.quiet is False
    # the resolved names live in the request: the parsed arguments are not changed
    assert args.controller is None and args.preset is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        req.out = "other.npz"
    assert listing(tmp_path) == []  # nothing written by the builder


def test_sweep_request_holds_the_grid_unallocated(tmp_path):
    args = _parse(["sweep", "--controller", "pid", "--param", "Kp=300:600:3", "--param", "Ki=5000:15000:2",
                   "--t1", "0.3", "--chunk-size", "4", "--top", "2", "--quiet", "--out", str(tmp_path / "s.npz")])
    req = _sweep.sweep_request(args)
    assert req.grid.names == ["Kp", "Ki"] and req.grid.size == 6 and req.grid.random is None
    values = req.grid.values()
    assert sorted(values) == ["Ki", "Kp"] and len(values["Kp"]) == 6
    assert req.chunk_size == 4 and req.top == 2 and req.metric == "rms_error_steady" and req.quiet
    assert req.checkpoint == Path(str(tmp_path / "s.npz") + ".chunks") and not req.resume
    assert req.sampled is None and req.common.controller_name == "pid"
    assert req.run_time.seconds > 0 and "6 configurations" in req.run_time.how
    assert listing(tmp_path) == []
    rnd = _sweep.sweep_request(_parse(["sweep", "--controller", "pid", "--param", "Kp=300:600:3", "--random", "5",
                                       "--seed", "7", "--t1", "0.3", "--out", str(tmp_path / "r.npz")]))
    assert rnd.grid.size == 5 and rnd.grid.seed == 7 and len(rnd.grid.values()["Kp"]) == 5


def test_montecarlo_request_defaults_to_the_plants_uncertain_parameters(tmp_path):
    args = _parse(["montecarlo", "--controller", "pid", "--samples", "3", "--t1", "0.2",
                   "--out", str(tmp_path / "m.npz")])
    req = _montecarlo.montecarlo_request(args)
    assert req.names == tuple(req.common.plant.uncertain_parameters())
    assert req.samples == 3 and req.spread == 0.2 and req.seed == 0 and req.json is None
    given = _montecarlo.montecarlo_request(_parse(["montecarlo", "--controller", "pid", "--samples", "3",
                                                   "--params", "m, Fext", "--out", str(tmp_path / "m.npz")]))
    assert given.names == ("m", "Fext")


def test_tune_request_resolves_gains_and_the_generalisation_check(tmp_path):
    out = str(tmp_path / "t.json")
    req = _tune.tune_request(_parse(["tune", "--controller", "pid", "--params", "Kp,Ki", "--t1", "0.2",
                                     "--out", out]))
    assert req.names == ("Kp", "Ki") and req.steps == 20 and req.starts == 1 and req.evaluate
    assert req.perturbed is None  # evaluate_generalisation's default: the plant's uncertain_parameters()
    assert req.common.options.solver == req.evaluate_options.solver
    assert req.common.controller_name == "pid" and req.common.preset == "paper"
    req = _tune.tune_request(_parse(["tune", "--controller", "pid", "--params", "Kp", "--perturb", "m,Fext",
                                     "--out", out]))
    assert req.perturbed == ("m", "Fext")
    assert req.adjoint == ej.ExponentialAdjoint()  # the continuous adjoint, the default
    req = _tune.tune_request(_parse(["tune", "--controller", "pid", "--params", "Kp", "--gradient", "reverse",
                                     "--out", out]))
    assert isinstance(req.adjoint, diffrax.RecursiveCheckpointAdjoint)
    req = _tune.tune_request(_parse(["tune", "--controller", "pid", "--params", "Kp", "--gradient", "adjoint",
                                     "--adjoint-dt", "1e-4", "--out", out]))
    assert req.adjoint.dt == 1e-4
    assert listing(tmp_path) == []


def test_certify_requests(tmp_path):
    req = _certify.certify_request(_parse(["certify", "--lambda0", "0.4"]))
    assert isinstance(req, _certify.CertifyRequest)
    assert req.lambda0 == 0.4 and req.bounds is None and req.loop.controller_name == "proposed-revised"
    sc = _certify.certify_request(_parse(["certify", "--scenario", "--controller", "pid", "--t1", "0.3"]))
    assert isinstance(sc, _certify.ScenarioRequest)
    # no --params: None is passed through, the library's default, the plant's uncertain_parameters()
    assert sc.params is None
    assert sc.drawn == tuple(sc.common.plant.uncertain_parameters())
    assert sc.n_samples > 0 and sc.epsilon == 0.01 and sc.beta == 1e-3 and sc.common.t1 == 0.3
    sc = _certify.certify_request(_parse(["certify", "--scenario", "--controller", "pid", "--params", "m,b1"]))
    assert sc.params == sc.drawn == ("m", "b1")


def test_certify_help_names_the_plants_uncertain_parameters(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["certify", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "the plant's uncertain_parameters()" in text
    assert ",".join(ej.EHS().uncertain_parameters()) in text


def test_reproduce_and_sample_rate_requests(tmp_path):
    req = _reproduce.reproduce_request(_parse(["reproduce", "--t1", "0.5", "--no-figures",
                                               "--out", str(tmp_path / "r")]))
    assert req.preset == "paper" and req.t1 == 0.5 and not req.figures and req.gains is None
    assert not (tmp_path / "r").exists()  # created only when it runs
    sr = _sample_rate.sample_rate_request(_parse(["sample-rate", "--controllers", "pid, adrc", "--grid", "1e-4,1e-3",
                                                  "--bits", "none,12", "--out", str(tmp_path / "s.json")]))
    assert sr.controllers == ("pid", "adrc") and sr.grid == (1e-4, 1e-3) and sr.bits == (None, 12)
    assert sr.options.solver.max_steps == sr.interval_steps == 2000
    assert listing(tmp_path) == []


# ---- tune --perturb ------------------------------------------------------------------------
TUNE = ["tune", "--controller", "pid", "--params", "Kp", "--t1", "0.2"]


@pytest.mark.parametrize("value, words", [
    ("nosuch", ["unknown plant parameter", "nosuch", "--perturb"]),
    ("Kp", ["unknown plant parameter", "Kp", "--perturb"]),
    ("m,m", ["--perturb", "twice"]),
    (",", ["--perturb", "names no plant parameter"]),
])
def test_tune_bad_perturb_exits_2_and_writes_nothing(tmp_path, capsys, monkeypatch, value, words):
    monkeypatch.setattr(_tune, "tune", lambda *a, **k: pytest.fail("tuning started before the input was refused"))
    refused(capsys, TUNE + ["--perturb", value, "--out", str(tmp_path / "t.json")], *words)
    assert listing(tmp_path) == []


def test_tune_perturb_with_no_evaluate_is_refused(tmp_path, capsys):
    refused(capsys, TUNE + ["--perturb", "m", "--no-evaluate", "--out", str(tmp_path / "t.json")],
            "--perturb", "--no-evaluate")
    assert listing(tmp_path) == []


def test_tune_perturb_reaches_the_generalisation_check(tmp_path, monkeypatch, capsys):
    """The named parameters are what `evaluate_generalisation` perturbs (the tuning and the
    check replaced by recorders: this test is about the hand-over, not the numbers)."""
    seen = {}
    fake = types.SimpleNamespace(meta={}, best_gains={"Kp": 500.0}, names=["Kp"], initial=[[400.0]],
                                 history={"cost": [1.0]})
    monkeypatch.setattr(_tune, "tune", lambda *a, **k: fake)

    def evaluate(plant, before, after, t1, **kw):
        seen.update(kw, t1=t1)
        return {"rows": []}

    monkeypatch.setattr(_tune, "evaluate_generalisation", evaluate)
    monkeypatch.setattr(_tune, "format_evaluation", lambda ev: "table")
    out = tmp_path / "t.json"
    assert _tune.run(_parse(TUNE + ["--perturb", "m,Fext", "--out", str(out)])) == 0
    assert seen["perturbed"] == ("m", "Fext") and seen["t1"] == 0.2
    assert json.loads(out.read_text())["controller"] == "pid"
    seen.clear()
    assert _tune.run(_parse(TUNE + ["--out", str(out)])) == 0
    assert seen["perturbed"] is None  # the plant's uncertain_parameters(), by the library's default
