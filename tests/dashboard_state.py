"""What a running dashboard serves at ``/state.json`` (what a new page gets), for the tests
that watch one without a browser."""

from __future__ import annotations

import json
import urllib.request
from typing import Any


def dashboard_state(url: str) -> dict[str, Any]:
    """``url``: the address the dashboard printed, ``http://HOST:PORT/``."""
    with urllib.request.urlopen(f"{url}state.json", timeout=10) as answer:
        return json.loads(answer.read())  # type: ignore[no-any-return]
