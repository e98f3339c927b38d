"""The dashboard's cost and delay: CPU per received sample and per browser, against the
terminal monitor measured in the same run, and the delay from a gateway's Zenoh put to the
value's appearance in a real browser's DOM.

    python bench/dashboard.py [--json] [--rate HZ] [--seconds S]

This process plays a gateway: a liveliness token and ekf-mu's 22 estimates at ``--rate``
samples a second (default 1,000: twenty gateways at their default 50 Hz), each sample's put
time kept by its ``seq``. One after the other, each given the same stream:

- the terminal monitor, ``--quiet`` (the baseline: it decodes and keeps each sample);
- the dashboard with no browser, then with one and with two headless Chromium pages open.

Each server's CPU time (user + system, ``/proc/<pid>/stat``) over the stream is divided by
the samples put. In the one-browser run the page records, for every update of one estimate's
cell, its ``seq`` and ``Date.now()``: the delay is that minus the shown sample's put time (one
clock, one host), p50 and p99, and the interval between updates (the decimation's, 50 ms at
the default 30 s window): a value on the page is at most one interval plus the delay old.
Needs Debian's ``/usr/bin/chromium`` for the browser rows.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from railobs_gateway.payload import EstimateSample, encode

BIN = Path(sys.executable).parent
PORT = 17530
ENDPOINT = f"tcp/127.0.0.1:{PORT}"
BASE = "railobs/bench/gear1"
NAMES = (
    *(f"omega_{w}_radps" for w in ("lr", "ll", "tr", "tl", "roller")),
    *(f"mu_{w}" for w in ("lr", "ll", "tr", "tl")),
    *(f"creep_force_{w}_n" for w in ("lr", "ll", "tr", "tl")),
    "reference_speed_mps",
    *(f"radius_correction_{w}" for w in ("lr", "ll", "tr", "tl")),
    *(f"adhesion_{w}" for w in ("lr", "ll", "tr", "tl")),
)
SETTLE_S = 3.0
"""Time for a subscriber's session to link and its declarations to reach the publisher."""
CHROMIUM_FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
WATCHED = "omega_lr_radps"
RECORD = """([estimate]) => {
  window.shown = [];
  const cell = document.querySelector(`td.value[data-estimate="${estimate}"]`);
  new MutationObserver(() => window.shown.push([+cell.dataset.seq, Date.now()]))
    .observe(cell, { attributes: true, attributeFilter: ["data-seq"] });
}"""


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def sample(seq: int, t_s: float) -> bytes:
    return encode(
        EstimateSample(
            t_s=t_s, seq=seq, observer="ekf-mu", health=0, names=NAMES,
            values=[10.0 + math.sin(t_s + k) for k in range(len(NAMES))],
            valid=[k % 3 != 0 for k in range(len(NAMES))], std=[0.05] * len(NAMES),
            units=dict.fromkeys(NAMES, "1"),
        ).payload()
    )  # fmt: skip


def publish(session: zenoh.Session, rate_hz: float, seconds: float) -> dict[int, float]:
    """``rate_hz`` samples a second for ``seconds``; each seq's put time, wall ms."""
    key = f"{BASE}/est/ekf-mu"
    put_ms: dict[int, float] = {}
    start = time.monotonic()
    for seq in range(1, int(rate_hz * seconds) + 1):
        deadline = start + seq / rate_hz
        while time.monotonic() < deadline:
            time.sleep(max(0.0, deadline - time.monotonic() - 0.0002))
        data = sample(seq, seq / rate_hz)
        put_ms[seq] = time.time() * 1000
        session.put(key, data)
    return put_ms


def measure(
    session: zenoh.Session, command: list[str], browsers: int, rate_hz: float, seconds: float
) -> dict[str, Any]:
    server = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        if "dashboard" in command:
            assert server.stdout is not None
            url = server.stdout.readline().split()[1]
        time.sleep(SETTLE_S)
        session.put(f"{BASE}/est/ekf-mu", sample(0, 0.0))  # the pages' cells exist from here
        shown = []
        with Browsers(url, browsers) as pages:
            before = cpu_s(server.pid)
            put_ms = publish(session, rate_hz, seconds)
            used = cpu_s(server.pid) - before
            time.sleep(1.0)
            if pages:
                shown = pages[0].evaluate("window.shown")
        rss = rss_mib(server.pid)
    finally:
        server.terminate()
        server.communicate(timeout=60)
    delays = [at - put_ms[seq] for seq, at in shown if seq in put_ms]
    row: dict[str, Any] = {
        "browsers": browsers,
        "samples": len(put_ms),
        "cpu_s": used,
        "cpu_us_per_sample": 1e6 * used / len(put_ms),
        "rss_mib": rss,
    }
    if delays:
        gaps = np.diff([at for _, at in shown])
        row |= {
            "dom_updates": len(delays),
            "delay_p50_ms": float(np.percentile(delays, 50)),
            "delay_p99_ms": float(np.percentile(delays, 99)),
            "update_interval_p50_ms": float(np.percentile(gaps, 50)),
            "update_interval_p99_ms": float(np.percentile(gaps, 99)),
        }
    return row


class Browsers:
    """``count`` headless Chromium pages open on ``url``; the first records its updates."""

    def __init__(self, url: str | None, count: int) -> None:
        self.url, self.count = url, count

    def __enter__(self) -> list[Any]:
        self.playwright = self.browser = None
        if not self.count:
            return []
        from playwright.sync_api import sync_playwright

        self.playwright = sync_playwright().start()
        self.browser = self.playwright.chromium.launch(
            executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS
        )
        pages = []
        for k in range(self.count):
            page = self.browser.new_page()
            page.goto(self.url)
            page.wait_for_selector(f'td.value[data-estimate="{WATCHED}"]', timeout=60_000)
            if k == 0:
                page.evaluate(RECORD, [WATCHED])
            pages.append(page)
        return pages

    def __exit__(self, *exc: object) -> None:
        if self.browser is not None:
            self.browser.close()
        if self.playwright is not None:
            self.playwright.stop()


def _label(browsers: int) -> str:
    return f"dashboard, {browsers} browser{'' if browsers == 1 else 's'}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument("--rate", type=float, default=1000.0, help="samples a second")
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each stream")
    args = parser.parse_args()
    client = ["--mode", "client", "--connect", ENDPOINT]
    monitor = [str(BIN / "railobs-gateway"), "monitor", *client, "--quiet"]
    dashboard = [str(BIN / "railobs-gateway"), "dashboard", *client, "--port", "0"]
    config = zenoh.Config()
    config.insert_json5("mode", '"router"')
    config.insert_json5("listen/endpoints", json.dumps([ENDPOINT]))
    config.insert_json5("scouting/multicast/enabled", "false")
    browsers = (0, 1, 2) if shutil.which("chromium") else (0,)
    with zenoh.open(config) as session:
        token = session.liveliness().declare_token(BASE)
        rows = {"monitor (baseline)": measure(session, monitor, 0, args.rate, args.seconds)}
        for count in browsers:
            rows[_label(count)] = measure(session, dashboard, count, args.rate, args.seconds)
        token.undeclare()
    baseline = rows["monitor (baseline)"]["cpu_us_per_sample"]
    for row in rows.values():
        row["cpu_ratio_to_monitor"] = row["cpu_us_per_sample"] / baseline
    if _label(1) in rows:
        per_browser = [
            (rows[_label(n)]["cpu_s"] - rows[_label(0)]["cpu_s"])
            / n / args.seconds
            for n in (1, 2)
        ]  # fmt: skip
        rows["per browser"] = {"cpu_share_of_a_core": float(np.mean(per_browser))}
    if args.json:
        print(json.dumps({"rate_hz": args.rate, "seconds": args.seconds, "rows": rows}))
    print(f"dashboard: {args.rate:.0f} samples/s of ekf-mu's 22 estimates for {args.seconds:.0f}"
          " s, each server's CPU per sample against the quiet terminal monitor's",
          file=sys.stderr)  # fmt: skip
    for name, row in rows.items():
        shown = ", ".join(f"{k} {v:.3g}" for k, v in row.items() if isinstance(v, float))
        print(f"  {name}: {shown}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
