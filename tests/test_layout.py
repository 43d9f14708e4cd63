"""The package's floors: no import runs upward, no circles, and only the application
floor talks to the user (argparse, matplotlib, printing, sys.exit)."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ehsjax"

# floor of each top-level part of the package (higher floors may import lower ones)
FLOORS = {
    "_core": 0,
    "_plant": 1,
    "_controller": 1,
    "_designs": 2,
    "_certificate": 2,
    "_loop": 3,
    "_batch": 4,
    "_app": 5,
    "plot": 5,
    "app": 5,
    "lowlevel": 5,
    "__init__": 6,
    "__main__": 6,
}
# parts on the same floor that must not import each other
SIBLINGS_APART = [("_plant", "_controller"), ("_designs", "_certificate")]
APP_ONLY = ("argparse", "matplotlib", "tqdm")


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).with_suffix("")
        yield ".".join(("ehsjax",) + rel.parts), path


def _part(module: str) -> str:
    return module.split(".")[1] if module.count(".") >= 1 else "__init__"


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = pkg[: len(pkg) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module, path):
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(module, path, node)
            if node.module is None:  # from . import a, b
                out += [(f"{target}.{a.name}", node.lineno) for a in node.names]
            else:
                out.append((target, node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
    return tree, out


def test_no_import_runs_upward():
    bad = []
    for module, path in _modules():
        part = _part(module)
        if part not in FLOORS:
            bad.append(f"{module}: part {part!r} has no floor")
            continue
        _, imports = _imports(module, path)
        for target, line in imports:
            if not target.startswith("ehsjax.") or target == "ehsjax":
                continue
            tpart = _part(target)
            if tpart == part:
                continue
            if FLOORS.get(tpart, 99) > FLOORS[part]:
                bad.append(f"{module}:{line} imports {target} (floor {FLOORS.get(tpart)} above {FLOORS[part]})")
            if (part, tpart) in SIBLINGS_APART or (tpart, part) in SIBLINGS_APART:
                bad.append(f"{module}:{line} imports its sibling {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles_between_modules():
    graph = {}
    names = {m for m, _ in _modules()}
    for module, path in _modules():
        _, imports = _imports(module, path)
        deps = set()
        for target, _ in imports:
            while target and target not in names:
                target = target.rpartition(".")[0]
            if target and target != module and not module.startswith(target + "."):
                deps.add(target)
        graph[module] = deps
    # packages' __init__ re-exports are edges too; a cycle through them is still a cycle
    state, cycles = {}, []

    def visit(n, stack):
        state[n] = 1
        for d in graph.get(n, ()):
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]) if d in stack else f"{n} -> {d}")
            elif state.get(d) is None:
                visit(d, stack + [d])
        state[n] = 2

    for n in graph:
        if state.get(n) is None:
            visit(n, [n])
    assert not cycles, "\n".join(cycles)


def test_only_the_application_floor_talks_to_the_user():
    bad = []
    for module, path in _modules():
        if FLOORS[_part(module)] >= 5:
            continue
        tree, imports = _imports(module, path)
        for target, line in imports:
            if target.split(".")[0] in APP_ONLY:
                bad.append(f"{module}:{line} imports {target}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else (f.attr if isinstance(f, ast.Attribute) else "")
                if name == "print" or (name == "exit" and isinstance(f, ast.Attribute)):
                    bad.append(f"{module}:{node.lineno} calls {name}")
            if isinstance(node, ast.Name) and node.id == "print" and isinstance(node.ctx, ast.Load):
                bad.append(f"{module}:{node.lineno} uses print")
    assert not bad, "\n".join(sorted(set(bad)))


def test_no_hasattr_probes_of_models():
    bad = []
    for module, path in _modules():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "hasattr":
                bad.append(f"{module}:{node.lineno}")
    assert not bad, "hasattr probes: " + ", ".join(bad)


# Every function of the package is at most 60 lines, docstring included. No allow-list:
# a longer job is written as named steps.
@pytest.mark.parametrize("limit", [60])
def test_functions_are_short(limit):
    long = []
    for module, path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    long.append(f"{module}.{node.name}: {n} lines")
    assert not long, "\n".join(long)


def _code_of(path: Path) -> str:
    if path.suffix == ".ipynb":
        nb = json.loads(path.read_text())
        return "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    return path.read_text()


def test_benchmarks_and_notebooks_use_public_names_only():
    bad = []
    files = sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "notebooks").glob("*.ipynb"))
    for path in files:
        code = _code_of(path)
        for lineno, line in enumerate(code.splitlines(), 1):
            s = line.strip()
            if ("ehsjax._" in s) and (s.startswith("from ") or s.startswith("import ") or "ehsjax._" in s):
                bad.append(f"{path.relative_to(ROOT)}:{lineno}: {s}")
    assert not bad, "\n".join(bad)
