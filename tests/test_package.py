"""The package's shape: no import cycles, no module importing a layer above its own, one
scene registry, no fallback for a hard dependency, files a reader can hold. Pure Python
(reads the sources; runs with ``HPM_PURE_PYTHON=1``)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "python" / "hpm_rs"

LAYERS = [
    {"_core", "util", "geometry", "flags"},
    {"options", "presets", "solids", "analysis"},
    {"io"},
    {"scenes"},
    {"run", "plotting"},
    {"cli", "__init__", "__main__"},
]
"""Each module may import its own layer's and lower layers' modules, never a higher one's:
the data of a run goes down the tree (CLI → options → scene → simulation → frames) and its
results come back up."""


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _imports(name: str, path: Path) -> set[str]:
    """The package modules ``name`` imports (anywhere in the file, functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("hpm_rs")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("hpm_rs"):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES or sub == "hpm_rs._core" else target)
    return {m for m in found if m != name and (m in MODULES or m == "hpm_rs._core")}


def _packages() -> set[str]:
    return {n for n, p in MODULES.items() if p.name == "__init__.py"}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> int:
    part = module.split(".")[1] if "." in module else "__init__"
    for k, names in enumerate(LAYERS):
        if part in names:
            return k
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def test_every_module_sits_in_a_layer_and_imports_none_above_it() -> None:
    upward = [
        f"{m} (layer {_layer(m)}) imports {d} (layer {_layer(d)})"
        for m, deps in GRAPH.items()
        for d in deps
        if _layer(d) > _layer(m)
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycles() -> None:
    # A package's __init__ importing its own submodules is how a package exports; every
    # other edge counts.
    def edges(m: str) -> set[str]:
        if m in _packages():
            return {d for d in GRAPH[m] if not d.startswith(m + ".")}
        return {d for d in GRAPH[m] if not (d in _packages() and m.startswith(d + "."))}

    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges(m)):
            if d not in GRAPH:
                continue
            if state.get(d) == 1:
                cycles.append([*stack[stack.index(d) :], d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(" → ".join(c) for c in cycles)


def test_the_graph_sees_the_edges_it_must() -> None:
    # The checks above are only as good as the graph: it must hold known edges.
    assert "hpm_rs.scenes.base" in GRAPH["hpm_rs.scenes.standing_wave"]
    assert "hpm_rs.io.checkpoint" in GRAPH["hpm_rs.run.runner"]
    assert "hpm_rs.scenes" in GRAPH["hpm_rs.run.runner"]
    assert "hpm_rs.options" in GRAPH["hpm_rs.scenes.fluid"]


def _assigned_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if isinstance(node, ast.AnnAssign):
            targets = [node.target]
        names |= {t.id for t in targets if isinstance(t, ast.Name)}
    return names


def test_one_scene_registry() -> None:
    holders = sorted(
        n
        for n, p in MODULES.items()
        if {"SCENES", "SCENE_SPECS"} & _assigned_names(p) and p.name != "__init__.py"
    )
    assert holders == ["hpm_rs.scenes.registry"]


@pytest.mark.parametrize("dependency", ["numpy", "tqdm", "matplotlib", "meshio", "h5py"])
def test_no_fallback_for_a_hard_dependency(dependency: str) -> None:
    # A hard dependency (pyproject.toml) is imported, never tried: no `except ImportError`
    # around it.
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Try):
                continue
            guarded = {
                a.name.split(".")[0]
                for n in node.body
                for a in getattr(n, "names", [])
                if isinstance(n, ast.Import)
            } | {(n.module or "").split(".")[0] for n in node.body if isinstance(n, ast.ImportFrom)}
            catches = any(
                isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
                for h in node.handlers
            )
            assert not (catches and dependency in guarded), f"{name} falls back for {dependency}"


def test_files_a_reader_can_hold() -> None:
    long = {n: len(p.read_text(encoding="utf-8").splitlines()) for n, p in MODULES.items()}
    assert {n: k for n, k in long.items() if k > 600} == {}
