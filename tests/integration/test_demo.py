"""``make demo`` as a user runs it, on a cut scenario: the dashboard's address first, the
dashboard serving the gateway while the rig runs, the monitor's record and both figures."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from dashboard_state import dashboard_state
from waiting import until

from railobs_sim.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]
SIMULATED_S = 4.0


def test_the_demo_serves_its_dashboard_while_the_rig_runs_and_draws_what_it_saw(
    tmp_path: Path,
) -> None:
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    scenario = tmp_path / "paper1-cut.toml"
    scenario.write_text(
        re.sub(r"(?m)^duration_s = .*$", f"duration_s = {SIMULATED_S}", text, count=1),
        encoding="utf-8",
    )
    out = tmp_path / "runs"
    demo = subprocess.Popen(
        [sys.executable, str(ROOT / "scripts" / "demo.py"), str(scenario), "--out", str(out),
         "--dashboard-port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert demo.stdout is not None
    first = next((line for line in demo.stdout if line.strip()), "")  # after a blank line
    address = re.search(r"dashboard: (http://127\.0\.0\.1:\d+/)", first)
    assert address, (first, demo.stderr.read() if demo.poll() is not None else "")
    url = address.group(1)
    served = until(
        lambda: (
            dashboard_state(url)["gateways"].get("railobs/rig/gear1", {}).get("state") == "live"
        ),
        120,
    )
    stdout, stderr = demo.communicate(timeout=300)
    assert demo.returncode == 0, stderr
    assert served, "the dashboard never showed the gateway live"
    recorded = [json.loads(line) for line in (out / "demo-monitor.jsonl").read_text().splitlines()]
    assert any(r["live"] and "/est/" in r["key"] for r in recorded)
    for figure in ("demo-gateway.png", "demo-monitor.png"):
        assert (out / figure).stat().st_size > 20_000, figure
    assert "vehicle_speed_max_err_kmh" in stdout
