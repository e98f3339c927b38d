"""A fleet watched in a real browser: two gateways, a Zenoh router, the dashboard, headless
Chromium; ``test_dashboard.py`` judges what this writes.

    unshare --net [--map-root-user] python dashboard_fleet.py OUT.json SCREENSHOT.png

SCREENSHOT is the whole page; beside it, ``<stem>-panel.png`` is the first gateway's panel.

Run inside a network namespace whose only interface is loopback (``udp_pair.py``). Here:

- a Zenoh router (this process's session, which also subscribes to every estimate as a
  monitor would, and records when each arrived);
- gateway ``rig/gear1`` in client mode on ``udp_multicast`` with paper 1's rig on its bus, and
  gateway ``rig/gear2`` on a virtual bus of its own with no rig (its inputs stale, its
  estimates flowing; a second multicast group would not do: python-can binds every group to
  one port, and Linux hands a socket on it every group's datagrams);
- ``railobs-gateway dashboard`` in client mode, opened in Debian's Chromium through
  Playwright, which records every update of the first gateway's estimate cells;
- a foreign peer putting well-formed estimates under a base with no liveliness token.

Then the rig is killed (its inputs must show stale) and the first gateway too (its panel
must show it gone, the second's stay live); the gateway is started again (its panel must come
back live by itself), and so is the dashboard server (the page must reconnect by itself).
Every step waits on what the page shows; the timeouts guard against a hang only.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from railobs_gateway.payload import EstimateSample, encode

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script
from udp_pair import START_S, loopback_only
from waiting import until

ROUTER = "tcp/127.0.0.1:17520"
GROUP = "239.74.163.2"
BASES = ("railobs/rig/gear1", "railobs/rig/gear2")
GHOST = "railobs/ghost/gear9"
DASHBOARD_PORT = 8050
BIN = Path(sys.executable).parent
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
"""As root in a sandbox with no network: no sandbox of its own, and no calls home."""
SCREENSHOT_AFTER_S = 11.0
"""Rig seconds into paper 1's case 1 when the screenshot is taken: traction, then braking."""
RECORD_UPDATES = """([base]) => {
  window.updates = [];
  for (const cell of document.querySelectorAll(`td.value[data-key="${base}"]`)) {
    new MutationObserver(() => window.updates.push([cell.dataset.estimate, +cell.dataset.seq,
      cell.textContent, cell.dataset.valid === "true", +cell.dataset.shownAtMs]))
      .observe(cell, { attributes: true, attributeFilter: ["data-seq"] });
  }
}"""


def gateway_config(folder: Path, unit: str, bus: str) -> Path:
    config = folder / f"{unit}.toml"
    config.write_text(
        f"[bus]\n{bus}\n"
        "[loop]\nrate_hz = 500.0\n"
        f'[zenoh]\nmode = "client"\nvehicle = "rig"\nunit = "{unit}"\nlisten = []\n'
        f'connect = ["{ROUTER}"]\n',
        encoding="utf-8",
    )
    return config


class Heard:
    """Every estimate sample the router's own subscriber got: ``seq -> (ms, values)``."""

    def __init__(self) -> None:
        self.samples: dict[str, dict[int, tuple[float, dict[str, Any]]]] = {b: {} for b in BASES}
        self.lock = threading.Lock()

    def take(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = json.loads(sample.payload.to_bytes())
        with self.lock:
            for base in BASES:
                if key.startswith(f"{base}/est/"):
                    self.samples[base][payload["seq"]] = (time.time() * 1000, payload["values"])


def forge(stop: threading.Event) -> None:
    """Well-formed estimates of a gateway that is not there (no liveliness token)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([ROUTER]))
    with zenoh.open(config) as session:
        seq = 0
        while not stop.wait(0.1):
            seq += 1
            sample = EstimateSample(
                t_s=seq * 0.1, seq=seq, observer="ekf-mu", health=0, names=("v",),
                values=[1.0], valid=[True], std=[0.1], units={"v": "m/s"},
            )  # fmt: skip
            session.put(f"{GHOST}/est/ekf-mu", encode(sample.payload()))


def start_gateway(config: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(BIN / "railobs-gateway"), "--config", str(config), "--log-json"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def start_dashboard() -> tuple[subprocess.Popen[str], str]:
    """The dashboard on ``DASHBOARD_PORT`` (a restarted one takes it again), and its URL."""
    dashboard = subprocess.Popen(
        [str(BIN / "railobs-gateway"), "dashboard", "--mode", "client", "--connect", ROUTER,
         "--port", str(DASHBOARD_PORT)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert dashboard.stdout is not None
    return dashboard, dashboard.stdout.readline().split()[1]


def state_of(page: Any, base: str) -> str | None:
    return page.evaluate(  # type: ignore[no-any-return]
        '([b]) => document.querySelector(`section[data-key="${b}"]`)?.dataset.state ?? null',
        [base],
    )


def main(out: str, screenshot: str) -> None:
    from playwright.sync_api import sync_playwright

    loopback_only()
    folder = Path(out).parent
    report: dict[str, Any] = {}
    heard = Heard()
    router_config = zenoh.Config()
    router_config.insert_json5("mode", '"router"')
    router_config.insert_json5("listen/endpoints", json.dumps([ROUTER]))
    router_config.insert_json5("scouting/multicast/enabled", "false")
    stop_forging = threading.Event()
    processes: dict[str, subprocess.Popen[str]] = {}
    with zenoh.open(router_config) as router:
        router.declare_subscriber("railobs/**", heard.take)
        buses = (f'interface = "udp_multicast"\nchannel = "{GROUP}"', 'interface = "virtual"')
        configs = [
            gateway_config(folder, u, b) for u, b in zip(("gear1", "gear2"), buses, strict=True)
        ]
        processes["gear1"], processes["gear2"] = map(start_gateway, configs)
        processes["dashboard"], url = start_dashboard()
        report["url"] = url
        assert until(lambda: all(heard.samples[b] for b in BASES), START_S), "no estimates"
        forger = threading.Thread(target=forge, args=(stop_forging,), daemon=True)
        forger.start()
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            errors: list[str] = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(url)
            cells = f'td.value[data-key="{BASES[0]}"]'
            page.wait_for_selector(cells, timeout=START_S * 1000)
            page.evaluate(RECORD_UPDATES, [BASES[0]])
            report["both_live"] = until(
                lambda: all(state_of(page, b) == "live" for b in BASES), START_S
            )
            report["ghost_state"] = until(lambda: state_of(page, GHOST) == "foreign", START_S)
            rig = subprocess.Popen(
                [str(BIN / "railobs-sim"), "rig", "paper1-case1", "-i", "udp_multicast", "-c",
                 GROUP], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
            time.sleep(SCREENSHOT_AFTER_S)
            report["rig_running_at_screenshot"] = rig.poll() is None
            page.screenshot(path=screenshot, full_page=True)
            panel = Path(screenshot).with_name(f"{Path(screenshot).stem}-panel.png")
            page.locator(f'section[data-key="{BASES[0]}"]').screenshot(path=panel)
            stale = f'section[data-key="{BASES[0]}"] .stale'
            report["fresh_while_rig_ran"] = until(  # every input seen fresh at some point
                lambda: page.get_attribute(stale, "data-stale") == "", START_S
            )
            rig.send_signal(signal.SIGKILL)
            rig.wait()
            report["stale_after_rig_killed"] = until(
                lambda: bool(page.get_attribute(stale, "data-stale")), START_S
            )
            report["stale_inputs"] = page.get_attribute(stale, "data-stale")
            processes["gear1"].send_signal(signal.SIGKILL)
            report["gone_after_gateway_killed"] = until(
                lambda: state_of(page, BASES[0]) == "gone", START_S
            )
            report["updates"] = page.evaluate("window.updates")
            with heard.lock:  # before its restart publishes its seqs again
                report["heard"] = dict(heard.samples[BASES[0]])
            processes["gear1 killed"] = processes.pop("gear1")
            processes["gear1"] = start_gateway(configs[0])
            report["live_after_gateway_restarted"] = until(
                lambda: state_of(page, BASES[0]) == "live", START_S
            )
            report["lost_shown_after_restart"] = {  # a restart is a new run, not a loss
                b: page.get_attribute(f'section[data-key="{b}"] .lost', "data-lost") for b in BASES
            }
            processes["dashboard"].send_signal(signal.SIGTERM)
            processes["dashboard"].wait(timeout=60)
            report["page_saw_server_go"] = until(
                lambda: not page.evaluate("window.railobsDashboard.connected"), START_S
            )
            processes["dashboard restarted"], _ = start_dashboard()
            report["page_reconnected"] = until(
                lambda: (
                    page.evaluate("window.railobsDashboard.connected")
                    and all(state_of(page, b) == "live" for b in BASES)
                ),
                START_S,
            )
            report["other_still_live"] = state_of(page, BASES[1]) == "live"
            report["stale_without_rig"] = page.get_attribute(
                f'section[data-key="{BASES[1]}"] .stale', "data-stale"
            )
            report["page"] = page.evaluate("window.railobsDashboard")
            report["page_errors"] = errors
            browser.close()
        stop_forging.set()
        forger.join()
        for name, process in processes.items():
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
            _, said = process.communicate(timeout=60)
            report[f"{name}_exit"] = process.returncode
            report[f"{name}_stderr"] = said[-4000:]
    Path(out).write_text(json.dumps(report), encoding="utf-8")


if __name__ == "__main__":
    if shutil.which(CHROMIUM) is None:
        raise SystemExit(f"no {CHROMIUM}: apt-get install chromium")
    main(*sys.argv[1:3])
