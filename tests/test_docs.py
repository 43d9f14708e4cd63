"""The documentation: README, API page, docstrings and the mkdocs site.

- every public name of `ehsjax` (and every public submodule, e.g. `ehsjax.plot`)
  has a docstring and is listed on `docs/api.md`, and the page lists nothing else;
- the site builds with `mkdocs build --strict` (skipped when the `docs` extra is
  not installed: `pip install -e ".[docs]"`). The build takes about 15 s on a
  2-core CPU (measured), so it is not marked slow;
- the README's test command is the one CI runs, and its local links resolve;
- (slow) the README's quickstart runs as printed.
"""

from __future__ import annotations

import ast
import importlib.util
import inspect
import os
import pkgutil
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ehsjax

ROOT = Path(__file__).resolve().parent.parent
API_PAGE = ROOT / "docs" / "api.md"
README = ROOT / "README.md"
PACKAGE_DIR = Path(ehsjax.__file__).resolve().parent
# The modules the site needs: mkdocs, mkdocs-material, mkdocstrings (+ its Python
# handler) and mkdocs-jupyter, i.e. the `docs` extra of pyproject.toml.
DOCS_MODULES = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python", "mkdocs_jupyter")


def public_names() -> list[str]:
    return sorted(n for n in dir(ehsjax) if not n.startswith("_"))


def public_submodules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(ehsjax.__path__) if not m.name.startswith("_"))


def api_page_entries() -> list[str]:
    """The `::: ehsjax.NAME` lines of the API page, in order."""
    return re.findall(r"^:::\s+ehsjax\.([A-Za-z_][\w.]*)\s*$", API_PAGE.read_text(encoding="utf-8"), re.M)


def _attribute_docstrings() -> dict[str, str]:
    """Module-level `NAME = value` followed by a string literal, anywhere in ehsjax.

    This is the attribute docstring that mkdocstrings shows for a constant (a
    tuple, a dict, a default `Solver`): at runtime such an object only has its
    type's docstring.
    """
    found: dict[str, str] = {}
    for path in PACKAGE_DIR.rglob("*.py"):
        body = ast.parse(path.read_text(encoding="utf-8")).body
        for stmt, nxt in zip(body, body[1:]):
            if isinstance(stmt, ast.Assign):
                targets = [t.id for t in stmt.targets if isinstance(t, ast.Name)]
            elif isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
                targets = [stmt.target.id]
            else:
                continue
            if (isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    and isinstance(nxt.value.value, str) and nxt.value.value.strip()):
                for t in targets:
                    found[t] = nxt.value.value
    return found


def _own_docstring(name: str, obj, attribute_docs: dict[str, str]) -> str | None:
    if inspect.ismodule(obj) or inspect.isroutine(obj) or hasattr(obj, "__wrapped__"):
        return inspect.getdoc(obj) or None
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__")
        # dataclasses and NamedTuples without a docstring get "Name(field, ...)".
        if not doc or doc.startswith(f"{obj.__name__}("):
            return None
        return doc
    return attribute_docs.get(name)


def test_every_public_name_has_a_docstring():
    attribute_docs = _attribute_docstrings()
    missing = [n for n in public_names() if not _own_docstring(n, getattr(ehsjax, n), attribute_docs)]
    missing += [f"{m} (module)" for m in public_submodules()
                if not inspect.getdoc(importlib.import_module(f"ehsjax.{m}"))]
    assert not missing, (
        "public names of ehsjax without a docstring (for a constant: a string literal on the line "
        f"after its assignment, which mkdocstrings shows): {missing}"
    )


def test_api_page_lists_every_public_name_and_nothing_else():
    listed = api_page_entries()
    expected = public_names() + public_submodules()
    missing = [n for n in expected if n not in listed]
    stale = [n for n in listed if n not in expected]
    repeated = sorted({n for n in listed if listed.count(n) > 1})
    assert not missing, f"add to docs/api.md (one `::: ehsjax.NAME` line each): {missing}"
    assert not stale, f"docs/api.md lists names ehsjax no longer has: {stale}"
    assert not repeated, f"docs/api.md lists these twice: {repeated}"


def test_readme_test_command_is_the_one_ci_runs():
    ci = ROOT / ".ci" / "run"
    if not ci.exists():
        pytest.skip("no .ci/run in this checkout")
    command = 'pip install -e ".[test]" && python -m pytest -q'
    assert command in ci.read_text(encoding="utf-8")
    assert f"```bash\n{command}\n```" in README.read_text(encoding="utf-8")


def test_readme_local_links_resolve():
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    local = [link.split("#")[0] for link in links if "://" not in link and not link.startswith("#")]
    missing = [link for link in local if link and not (ROOT / link).exists()]
    assert not missing, f"README links to missing files: {missing}"


def _missing_docs_tools() -> list[str]:
    missing = []
    for mod in DOCS_MODULES:
        try:
            if importlib.util.find_spec(mod) is None:
                missing.append(mod)
        except ModuleNotFoundError:
            missing.append(mod)
    return missing


def test_site_builds_strict(tmp_path):
    missing = _missing_docs_tools()
    if missing:
        pytest.skip(f"documentation tools not installed ({', '.join(missing)}); "
                    "install them with: pip install -e \".[docs]\"")
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
         "--site-dir", str(site)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, f"mkdocs build --strict failed after {elapsed:.1f} s:\n{proc.stdout}\n{proc.stderr}"
    html = (site / "api" / "index.html").read_text(encoding="utf-8")
    not_rendered = [n for n in public_names() + public_submodules() if f'id="ehsjax.{n}"' not in html]
    assert not not_rendered, f"on docs/api.md but not rendered by mkdocstrings: {not_rendered}"
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        assert (site / "notebooks" / nb.stem / "index.html").exists(), f"notebook {nb.name} not rendered"


def _readme_quickstart() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quickstart", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_readme_quickstart_runs(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _readme_quickstart()], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "'success': True" in proc.stdout, proc.stdout


def _api_sections() -> dict[str, str]:
    """`## ` section title -> its text, of the API page."""
    parts = re.split(r"^## (.+)$", API_PAGE.read_text(encoding="utf-8"), flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_api_page_groups_have_a_purpose_and_an_example():
    """Every group of top-level names on the API page starts with a line saying what it
    is for and shows a short example; the public modules carry theirs in the module
    docstring (`ehsjax.app`, `ehsjax.lowlevel`) or in the section."""
    missing = []
    for title, text in _api_sections().items():
        names = re.findall(r"^:::\s+ehsjax\.([A-Za-z_]\w*)\s*$", text, re.M)
        if not names or names[0] in public_submodules():
            continue
        before = text.split(":::", 1)[0]
        if not re.search(r"^[A-Z`].*\S", before, re.M):
            missing.append(f"{title}: no line saying what the group is for")
        if "```python" not in before:
            missing.append(f"{title}: no example")
    assert not missing, "\n".join(missing)


def _api_examples() -> str:
    blocks = re.findall(r"```python\n(.*?)```", API_PAGE.read_text(encoding="utf-8"), re.S)
    for mod in ("app", "lowlevel"):
        blocks += re.findall(r"```python\n(.*?)```", inspect.getdoc(importlib.import_module(f"ehsjax.{mod}")), re.S)
    return "import ehsjax as ej\n" + "\n".join(blocks)


@pytest.mark.slow
def test_api_page_examples_run(tmp_path):
    """The API page's examples, in order, as one script (2 to 7 min on a shared 2-core CPU)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _api_examples()], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
