"""Print the Zenoh payload schema: the reference of every field, or its JSON Schema.

    railobs-gateway schema [--json] [-o FILE]

The Markdown is ``docs/zenoh-payload.md``; ``--json`` is the JSON Schema (draft 2020-12) of
the three payloads, for a reader in another language.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from railobs_gateway.payload import json_schema, schema_markdown


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="the JSON Schema, not Markdown")
    parser.add_argument("-o", "--output", type=Path, help="write to FILE (default: stdout)")


def run(args: argparse.Namespace) -> int:
    text = json.dumps(json_schema(), indent=2) + "\n" if args.json else schema_markdown()
    if args.output is None:
        print(text, end="")
    else:
        args.output.write_text(text, encoding="utf-8")
    return 0
