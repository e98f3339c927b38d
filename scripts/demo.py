"""``make demo``: the rig emulator, the gateway, the live monitor and the browser dashboard on
the embedded defaults.

One process hosts the rig emulator and the gateway on python-can's virtual
bus (an in-process bus; ``-i socketcan -c vcan0`` puts them on a real one);
the terminal monitor and the dashboard (``http://127.0.0.1:8050/``, its URL printed first)
are processes of their own that watch the gateway over Zenoh (peer mode on loopback). At
the end: the gateway's estimation errors against the simulated truth (the offline run of
the same scenario: the rig steps the plant exactly as the offline simulator does) and
figures.

    python scripts/demo.py [SCENARIO] [-i virtual] [-c railobs-demo] [--out runs]
                           [--dashboard-port 8050]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np

from railobs.evaluation import EstimateSeries
from railobs.metrics import evaluate
from railobs.observers import Estimate
from railobs.plants import PLANTS
from railobs_gateway.config import GatewayConfig, ObserverEntry, load_config
from railobs_gateway.gateway import Gateway
from railobs_gateway.launch import run_with_zenoh
from railobs_sim.observer_settings import observer_settings
from railobs_sim.plot import plot_estimates
from railobs_sim.rig import RigEmulator
from railobs_sim.runner import simulate
from railobs_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
MONITOR_START_S = 3.0
DASHBOARD_HOLD_S = 5.0
"""How long the dashboard keeps serving after the rig's run."""


class Recorder:
    """The primary observer's estimates at every tick, for the summary."""

    def __init__(self, observer: str) -> None:
        self.observer = observer
        self.rows: list[tuple[float, Estimate]] = []

    def __call__(self, t_s: float, name: str, estimate: Estimate) -> None:
        if name == self.observer:
            self.rows.append((t_s, estimate))

    def series(self, names: tuple[str, ...], offset_s: float) -> EstimateSeries:
        t = np.array([t for t, _ in self.rows]) - offset_s
        keep = t > 0
        estimates = [e for (_, e), k in zip(self.rows, keep, strict=True) if k]
        return EstimateSeries.of(names, t[keep], estimates)


def open_dashboard(port: int, duration_s: float) -> subprocess.Popen[str] | None:
    """The dashboard, serving from now for ``duration_s``; its URL printed. None, with its
    reason printed, where it cannot serve (a port in use, no aiohttp): the demo goes on."""
    dashboard = subprocess.Popen(
        [sys.executable, "-m", "railobs_gateway.cli", "dashboard", "--port", str(port),
         "--duration", str(duration_s)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert dashboard.stdout is not None
    line = dashboard.stdout.readline().strip()
    if not line:
        dashboard.wait(timeout=60)
        print("demo: no dashboard (its reason is above); the terminal monitor still runs")
        return None
    print(f"\n  {line}: open it in a browser while the rig runs\n", flush=True)
    time.sleep(2.0)  # read before the monitor's view takes the screen
    return dashboard


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default="paper1-case1")
    parser.add_argument("-i", "--interface", default="virtual")
    parser.add_argument("-c", "--channel", default="railobs-demo")
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--dashboard-port", type=int, default=8050, help="0: any free port")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    settings = observer_settings(scenario)
    base = load_config(
        None, overrides={"bus.interface": args.interface, "bus.channel": args.channel}
    )
    observer = PLANTS[scenario.plant.name].default_observer
    tuning = ROOT / "docs" / "tuned" / f"{observer}.toml"
    config = GatewayConfig(
        bus=base.bus,
        plant=type(base.plant)(name=scenario.plant.name),
        loop=type(base.loop)(
            rate_hz=settings.rate_hz, measurement_lag_s=settings.measurement_lag_s
        ),
        observers=(
            ObserverEntry(
                observer,
                tuning=str(tuning) if tuning.exists() else None,
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            ),
        ),
        zenoh=base.zenoh,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    recorder = Recorder(observer)
    duration = scenario.settings.scenario.duration_s
    dashboard = open_dashboard(args.dashboard_port, duration + MONITOR_START_S + DASHBOARD_HOLD_S)
    monitor = subprocess.Popen(
        [sys.executable, "-m", "railobs_gateway.cli", "monitor", "--duration",
         str(duration + MONITOR_START_S + 1.0), "--record", str(args.out / "demo-monitor.jsonl"),
         "--plot", str(args.out / "demo-monitor.png")],
    )  # fmt: skip
    with (
        can.Bus(interface=args.interface, channel=args.channel) as gateway_bus,
        can.Bus(interface=args.interface, channel=args.channel) as rig_bus,
    ):
        gateway = Gateway(config, gateway_bus, on_estimates=recorder)
        stop = threading.Event()
        rig = RigEmulator(scenario, rig_bus)
        rig_started: list[float] = []

        def run_rig() -> None:
            time.sleep(MONITOR_START_S)  # the monitor and the gateway are up first
            rig_started.append(time.monotonic())
            report = rig.run(threading.Event())
            time.sleep(0.2)
            stop.set()
            print(report.summary(scenario.name), file=sys.stderr)

        threading.Thread(target=run_rig, daemon=True).start()
        counters = run_with_zenoh(gateway, config, stop)
    monitor.wait(timeout=60)
    if dashboard is not None:
        dashboard.terminate()
        dashboard.wait(timeout=60)
    print(f"gateway: {counters.summary()}")
    offline = simulate(scenario)
    names = gateway.estimate_names(observer)
    series = recorder.series(names, rig_started[0] - gateway.started_s)
    metrics = evaluate(offline, series, observer)
    print(f"\n{observer} in the gateway, against the simulated truth of {scenario.name}:")
    for key, value in metrics.as_dict().items():
        if isinstance(value, float):
            print(f"  {key:28s} {value:.4g}")
    figure = args.out / "demo-gateway.png"
    plot_estimates(offline, series, figure)
    (args.out / "demo-metrics.json").write_text(json.dumps(metrics.as_dict()) + "\n")
    seen = args.out / "demo-monitor.png"
    print(f"figures: {figure} (estimates against the truth), {seen} (what the monitor saw)")
    return 0 if metrics.finite else 1


if __name__ == "__main__":
    sys.exit(main())
