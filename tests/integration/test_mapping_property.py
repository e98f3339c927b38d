"""Any running-gear mapping check-mapping accepts starts the gateway and the rig, and the rig's
log through it replays in the gateway to what ``railobs eval`` of that log gives, to 1e-9.

The mappings are drawn around the shipped one: each input's gear scale and sign and offset,
"not available" codes, protection signals in Motorola notation, a tolerance for lost frames.
Hypothesis draws a few, deterministically (each is a rig run, a replay and an evaluation)."""

from __future__ import annotations

import argparse
import re
import shutil
import threading
import tomllib
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from railobs.canbus.database import load_database
from railobs.canbus.mapping import load_mapping, shipped_mapping_path
from railobs_gateway.cli import check_mapping
from railobs_gateway.config import (
    BusSettings,
    GatewayConfig,
    LoopSettings,
    ObserverEntry,
    ZenohSettings,
)
from railobs_gateway.gateway import Gateway
from railobs_sim.canlog import read_log, reference_run
from railobs_sim.evaluate import build_for, score
from railobs_sim.observer_settings import observer_settings
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
SECONDS = 1.0
INPUT = re.compile(r'^(\w+) = \{ frame = "(\w+)", signal = "(\w+)" \}$')
PROTECTION = (
    (" SG_ Counter : 48|4@1+ (1,0) [0|15]", " SG_ Counter : 51|4@0+ (1,0) [0|15]"),
    (" SG_ Checksum : 56|8@1+", " SG_ Checksum : 63|8@0+"),
)  # fmt: skip
"""The rig frames' protection signals, Intel to Motorola notation in the same bits."""

entries = st.fixed_dictionaries(
    {
        "scale": st.sampled_from([1.0, -1.0, 2.5, -0.5]),
        "offset": st.sampled_from([0.0, 0.0, 1.5]),
        "not_available": st.booleans(),
    }
)


def _top_code(frame: str, signal: str) -> int:
    """A signal's highest raw code: far outside any of the shipped signals' ranges."""
    found = load_database().get_message_by_name(frame).get_signal_by_name(signal)
    return 2 ** (found.length - 1) - 1 if found.is_signed else 2**found.length - 1


def _mapping(folder: Path, drawn: dict[str, dict], motorola: bool, delta: int) -> Path:  # type: ignore[type-arg]
    dbc = (ROOT / "dbc" / "railobs.dbc").read_text(encoding="utf-8")
    if motorola:
        for old, new in PROTECTION:
            dbc = dbc.replace(old, new)
    (folder / "railobs.dbc").write_text(dbc, encoding="utf-8")
    lines, plant = [], None
    for line in shipped_mapping_path().read_text(encoding="utf-8").splitlines():
        if line.startswith("[plants."):
            plant = line
        found = INPUT.match(line)
        if plant == "[plants.running-gear.inputs]" and found and found.group(1) in drawn:
            channel, frame, signal = found.groups()
            entry = drawn[channel]
            extra = f", scale = {entry['scale']}, offset = {entry['offset']}"
            if entry["not_available"]:
                extra += f", not_available = {_top_code(frame, signal)}"
            line = f'{channel} = {{ frame = "{frame}", signal = "{signal}"{extra} }}'
        lines.append(line)
    text = "\n".join(lines) + "\n"
    if delta > 1:
        text += f"\n[frames.RigWheelSpeed12]\nmax_delta_counter = {delta}\n"
    (folder / "railobs.mapping.toml").write_text(text, encoding="utf-8")
    return folder / "railobs.mapping.toml"


CHANNELS = ("omega_lr_radps", "omega_roller_radps", "motor_torque_tr_nm", "creep_force_ll_n")


@settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    drawn=st.fixed_dictionaries({channel: entries for channel in CHANNELS}),
    motorola=st.booleans(),
    delta=st.integers(1, 3),
)
def test_an_accepted_mapping_runs_the_rig_and_replays_as_it_evaluates(
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
    drawn: dict[str, dict],  # type: ignore[type-arg]
    motorola: bool,
    delta: int,
) -> None:
    folder = tmp_path_factory.mktemp("drawn")
    path = _mapping(folder, drawn, motorola, delta)
    status = check_mapping.run(argparse.Namespace(config=None, mapping=path))
    said = capsys.readouterr().err
    assert status == 0, said  # every draw is a bus the gateway can run on
    mapping = load_mapping(path)
    scenario_path = resolve("paper1-case1")
    text = scenario_path.read_text(encoding="utf-8")
    scenario = parse_scenario(
        tomllib.loads(re.sub(r"(?m)^duration_s = .*$", f"duration_s = {SECONDS}", text, count=1)),
        source=str(scenario_path),
    )
    log = folder / "rig.log"
    with (
        can.Bus(interface="virtual", channel=f"drawn-{folder.name}") as bus,
        can.Logger(log) as logger,
    ):
        RigEmulator(scenario, bus, speed=50.0, mapping=mapping, listener=logger).run(
            threading.Event()
        )
    recorded = reference_run(read_log(log, "running-gear", mapping), scenario, str(log))
    _, offline = score(build_for("ekf-pe", scenario, recorded, None), recorded)
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="drawn-replay", mapping=str(path)),
        loop=LoopSettings(
            rate_hz=500.0, measurement_lag_s=observer_settings(scenario).measurement_lag_s
        ),
        observers=(
            ObserverEntry(
                "ekf-pe",
                initial_speed_mps=scenario.observer_initial_speed_mps(),
                initial_mu0=scenario.observer_initial_mu0(),
            ),
        ),
        zenoh=ZenohSettings(enabled=False),
    )
    replayed: dict[float, np.ndarray] = {}
    with can.Bus(interface="virtual", channel="drawn-replay") as bus:
        gateway = Gateway(
            config, bus, on_estimates=lambda t, _, e: replayed.__setitem__(round(t, 6), e.values)
        )
        counters = gateway.replay(can.LogReader(log))
    assert counters.received_add_up() and not counters.rejected, counters
    common = [k for k, t in enumerate(offline.time_s) if round(float(t), 6) in replayed]
    assert len(common) > 0.95 * len(offline.time_s)
    for k in common:
        np.testing.assert_allclose(
            replayed[round(float(offline.time_s[k]), 6)], offline.values[k], atol=1e-9
        )
    shutil.rmtree(folder)
