"""TOML text of tables and values, for tests that write files from data (no writer ships
with Python, and none is a dependency)."""

from __future__ import annotations

import json
from typing import Any


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # nan, inf and -inf are TOML too
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return json.dumps(value)


def toml_text(table: dict[str, Any], prefix: str = "") -> str:
    """``table`` as TOML: its values, then each sub-table under its dotted header."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in table.items()
             if not isinstance(v, dict) or not v]  # fmt: skip
    text = "\n".join(lines) + "\n"
    for key, value in table.items():
        if isinstance(value, dict) and value:
            header = f"{prefix}.{json.dumps(key)}" if prefix else json.dumps(key)
            text += f"\n[{header}]\n" + toml_text(value, header)
    return text
