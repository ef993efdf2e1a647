"""The package's layers, read from the source (every import, at module level or inside a function):
sim -> envs -> modules / objectives / data -> trainers / eval, deploy beside them without trainers or
Newton, and no import cycle anywhere."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "torchloco"
LOW = {"keys", "configutil", "checkpoint", "pretrained"}
"""Modules everything may import; they import only each other."""
FORBIDDEN = {
    "sim": {"envs", "modules", "objectives", "data", "trainers", "eval", "deploy"},
    "envs": {"modules", "objectives", "data", "trainers", "eval", "deploy"},
    "modules": {"sim", "envs", "trainers", "eval", "deploy"},
    "objectives": {"sim", "envs", "trainers", "eval", "deploy"},
    "data": {"sim", "envs", "modules", "objectives", "trainers", "eval", "deploy"},
    "robots": {"sim", "envs", "modules", "objectives", "data", "trainers", "eval", "deploy"},
    "deploy": {"trainers"},
}
SIM_BACKEND = "torchloco.deploy.sim_backend"
"""The one deploy module that drives the simulator (a LocomotionEnv behind the robot interface)."""
PHYSICS = ("newton", "warp")


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """``(torchloco modules, other top-level packages)`` that ``path`` imports anywhere in its code."""
    ours, others = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if not name.startswith("torchloco"):
                others.add(name.split(".")[0])
                continue
            while name and name not in MODULES:  # ``from pkg import function`` names the module pkg
                name = name.rpartition(".")[0]
            if name:
                ours.add(name)
    return ours, others


IMPORTS = {name: _imports(path) for name, path in MODULES.items()}
GRAPH = {name: {m for m in ours if m != name and m != "torchloco"} for name, (ours, _) in IMPORTS.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _reach(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for m in GRAPH[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    return seen


def test_no_import_cycles():
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_nothing_above_it(layer):
    bad = sorted(
        f"{m} -> {t}"
        for m, ts in GRAPH.items()
        if _layer(m) == layer
        for t in ts
        if _layer(t) in FORBIDDEN[layer] and not (m == SIM_BACKEND and _layer(t) in {"envs", "sim"})
    )
    assert not bad, f"{layer}/ imports what it must not: {bad}"


def test_low_modules_import_only_each_other():
    bad = sorted(f"{m} -> {t}" for m, ts in GRAPH.items() if _layer(m) in LOW for t in ts if _layer(t) not in LOW)
    assert not bad, f"keys / configutil / checkpoint / pretrained import higher layers: {bad}"


def test_deploy_reaches_neither_trainers_nor_newton():
    """A deployed policy runs on a robot: deploy/ (but its simulator backend) never loads training code or
    Newton / Warp, however indirectly."""
    physics = {m for m, (_, others) in IMPORTS.items() if others & set(PHYSICS)}
    assert physics, "expected the simulator modules to import Newton / Warp"
    for module in sorted(m for m in GRAPH if _layer(m) == "deploy" and m != SIM_BACKEND):
        reached = _reach(module)
        assert not {m for m in reached if _layer(m) == "trainers"}, f"{module} reaches trainers/"
        assert not reached & physics, f"{module} reaches Newton / Warp through {sorted(reached & physics)}"
