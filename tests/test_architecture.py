"""The Python package's shape, read from its source: no module imports one that imports it back,
and no function is over 100 lines (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "encircle"
MAX_FUNCTION_LINES = 100


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, ast.Module]:
    return {_module_name(p): ast.parse(p.read_text(), str(p)) for p in PACKAGE.rglob("*.py")}


def _imports(tree: ast.Module, known: set[str]) -> set[str]:
    """The package's modules that `tree` imports anywhere (in a function too, as a cycle through
    a deferred import is a cycle all the same), with the packages each import runs."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from encircle.x import y` imports encircle.x.y when that is a module.
            names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
        else:
            continue
        for name in names:
            parts = name.split(".")
            found |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)} & known
    return found


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph` (a list of modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for succ in sorted(graph[node]):
            if state.get(succ) == 1:
                return [*path[path.index(succ) :], succ]
            if succ not in state and (found := visit(succ)) is not None:
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules) | {"encircle._native"}
    graph = {name: _imports(tree, known) - {name} for name, tree in modules.items()}
    graph["encircle._native"] = set()
    # A module's import of its own package runs the package's __init__ first: that is no
    # dependency of the package on the module.
    for name in graph:
        graph[name] -= {p for p in graph[name] if name.startswith(p + ".") and p != "encircle"}
    return graph


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 30, "the walk found the package's modules"
    assert "encircle.learning.training" in graph["encircle.learning.sweep"]
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_the_cycle_search_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_library_does_not_depend_on_the_command_line():
    graph = import_graph()
    users = sorted(name for name, deps in graph.items() if "encircle.cli" in deps)
    assert users == [], f"{users} import encircle.cli"


def long_functions(limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """Every function of the package over `limit` lines (decorators excluded)."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if lines > limit:
                    where = path.relative_to(PACKAGE.parent)
                    found.append(f"{where}:{node.lineno} {node.name} ({lines} lines)")
    return found


def test_no_function_is_over_100_lines():
    assert long_functions() == []
    assert long_functions(limit=60), "the walk sees the package's longer functions"


def test_the_documented_import_paths_resolve():
    """The paths the README and docs show, each the module or object where the code lives."""
    import gymnasium

    import encircle
    from encircle import encircle_v1
    from encircle.envs import batch_env, gym_env, pettingzoo_env
    from encircle.learning import experiment, sweep

    assert encircle.parallel_env is encircle_v1.parallel_env
    assert isinstance(encircle.parallel_env(), pettingzoo_env.EncircleParallelEnv)
    assert encircle.BatchEnv is batch_env.BatchEnv
    assert encircle.EnvConfig is encircle._native.EnvConfig
    assert encircle.experiment is experiment and encircle.sweep is sweep
    assert "Experiment" in (encircle.experiment.__doc__ or "")
    env = gymnasium.make("encircle/Encircle-v0")
    assert isinstance(env.unwrapped, gym_env.EncircleGymEnv)
    pytest.importorskip("stable_baselines3")
    from encircle.sb3 import EncircleVecEnv

    assert EncircleVecEnv(1).num_envs == encircle.EnvConfig().resolved_scenario.n_pursuers
