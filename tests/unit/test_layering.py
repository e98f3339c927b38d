"""The layers stay layers and no module imports itself round a cycle.

``railobs`` is the library: it never imports CAN, Zenoh, plotting, the simulator or the
gateway. The simulator and the gateway both stand on it and never on each other (the
gateway's monitor may plot: matplotlib is one of its dependencies). Every
import counts, including those inside functions and under ``TYPE_CHECKING``: an import
put inside a function to break a cycle is still a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import railobs
import railobs_gateway
import railobs_sim

PACKAGES = {"railobs": railobs, "railobs_sim": railobs_sim, "railobs_gateway": railobs_gateway}

FORBIDDEN = {
    "railobs": {"can", "zenoh", "railobs_sim", "railobs_gateway", "matplotlib", "tqdm"},
    "railobs_sim": {"zenoh", "railobs_gateway"},
    "railobs_gateway": {"railobs_sim"},
}


def _module_files() -> dict[str, Path]:
    """Every project module's dotted name and its file."""
    modules = {}
    for name, package in PACKAGES.items():
        root = Path(package.__file__).parent
        for path in root.rglob("*.py"):
            parts = [name, *path.relative_to(root).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _imported(module: str, path: Path, known: set[str]) -> set[str]:
    """The names ``module`` imports, anywhere in its file: a ``from a import b`` names
    ``a.b`` when that is a module, else ``a``."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                names.add(candidate if candidate in known else base)
    return names


def _graph() -> dict[str, set[str]]:
    files = _module_files()
    known = set(files)
    return {module: _imported(module, path, known) for module, path in files.items()}


def _cycle_from(start: str, graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle through ``start`` in the project's own modules, if there is one."""
    stack = [(start, [start])]
    seen = set()
    while stack:
        module, trail = stack.pop()
        for target in graph.get(module, ()):
            if target == start:
                return [*trail, start]
            if target in graph and target not in seen:
                seen.add(target)
                stack.append((target, [*trail, target]))
    return None


def test_the_graph_holds_every_package_and_their_imports() -> None:
    graph = _graph()
    assert {m.split(".")[0] for m in graph} == set(PACKAGES)
    assert "railobs.observers" in graph["railobs_gateway.parts"]
    assert "railobs_sim.sweep" in graph["railobs_sim.plot"]


def test_no_module_imports_itself_round_a_cycle() -> None:
    graph = _graph()
    cycles = {" -> ".join(c) for m in graph if (c := _cycle_from(m, graph)) is not None}
    assert cycles == set()


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c", "os"}, "c": {"a"}, "d": {"a"}}
    assert _cycle_from("a", graph) == ["a", "b", "c", "a"]
    assert _cycle_from("d", graph) is None


def test_each_layer_imports_nothing_above_it() -> None:
    offenders = [
        f"{module}: {target}"
        for module, targets in _graph().items()
        for target in targets
        if target.split(".")[0] in FORBIDDEN[module.split(".")[0]]
    ]
    assert offenders == []
