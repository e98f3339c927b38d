"""The library stays a library: railobs never imports CAN, Zenoh, the simulator or the gateway."""

import ast
from pathlib import Path

import railobs

FORBIDDEN = {"can", "zenoh", "railobs_sim", "railobs_gateway", "matplotlib", "tqdm"}


def test_railobs_imports_nothing_above_it() -> None:
    offenders = []
    for path in Path(railobs.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert offenders == []
