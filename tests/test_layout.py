"""The package's layout, checked from its source: imports one way, no private names across modules, small modules.

Parses every module of ``gearhbm`` (imports inside functions too) and builds the graph of
module-to-module imports; a cycle in it, an import of another module's private name (``_x``), a
module over 500 lines, or a test that reaches into a private name of the package fails here.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "gearhbm"
MAX_LINES = 500


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(name: str, importer: str, level: int) -> str:
    if level == 0:
        return name
    base = importer.split(".")
    if not _is_package(importer):
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _imports(name: str):
    """(target module, imported names, line) of every import in module ``name``, at any depth."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "gearhbm":
                    yield a.name, [], node.lineno, a.asname
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(node.module or "", name, node.level)
            if mod.split(".")[0] != "gearhbm":
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                if sub in MODULES:          # "from gearhbm.numerics import hbm": an import of a module
                    yield sub, [], node.lineno, a.asname or a.name
                else:
                    yield mod, [a.name], node.lineno, None


def _graph() -> dict[str, set[str]]:
    g = {m: set() for m in MODULES}
    for m in MODULES:
        for target, _, _, _ in _imports(m):
            if target in MODULES and target != m:
                g[m].add(target)
    return g


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_aliases(tree) -> dict[str, str]:
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    out[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("gearhbm"):
            for a in node.names:
                if f"{node.module}.{a.name}" in MODULES:
                    out[a.asname or a.name] = f"{node.module}.{a.name}"
    return out


def _private_uses(path: Path, own: str | None) -> list[str]:
    """Private names of other gearhbm modules that ``path`` imports or reaches as ``module._x``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = _resolve(node.module or "", own, node.level) if own else (node.module or "")
            if mod.split(".")[0] == "gearhbm" and mod != own:
                found += [f"{path.name}:{node.lineno} from {mod} import {a.name}" for a in node.names if _private(a.name)]
    aliases = _module_aliases(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and _private(node.attr):
            target = aliases.get(node.value.id)
            if target and target != own:
                found.append(f"{path.name}:{node.lineno} {node.value.id}.{node.attr} ({target})")
    return found


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_no_private_names_across_modules():
    found = [u for m, p in MODULES.items() for u in _private_uses(p, m)]
    assert found == []


def test_tests_use_public_names():
    found = [u for p in sorted((ROOT / "tests").glob("*.py")) for u in _private_uses(p, None)]
    assert found == []


def test_modules_are_small():
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}


def test_layers_are_subpackages():
    packages = [m for m in MODULES if _is_package(m) and m.count(".") == 1]
    assert len(packages) >= 4, packages


@pytest.mark.parametrize("case", ["cycle", "private"])
def test_the_checks_can_fail(case, monkeypatch):
    """The checker finds what it is for: a two-module cycle, a private import."""
    g = {"a": {"b"}, "b": {"a"}, "c": set()}
    assert _cycles(g) == [["a", "b"]]
    assert _private("_run") and not _private("__version__") and not _private("run")


if __name__ == "__main__":          # a readable report: python test_layout.py
    print("cycles:", *_cycles(_graph()), sep="\n  ")
    print("private across modules:", *[u for m, p in MODULES.items() for u in _private_uses(p, m)], sep="\n  ")
    print("tests on private names:", *[u for p in sorted((ROOT / "tests").glob("*.py")) for u in _private_uses(p, None)], sep="\n  ")
    print("long modules:", *[f"{m} {n}" for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) > MAX_LINES], sep="\n  ")
