"""A timeout of a channel's own: its frame is stale once that channel outlives it, not the
frame's cycle time (a signal refreshed apart from the rest of its frame)."""

from __future__ import annotations

import shutil
import threading
import tomllib
from pathlib import Path

import can
import pytest

from railobs.canbus.mapping import load_mapping, shipped_mapping_path
from railobs.config import ConfigError
from railobs_gateway.config import BusSettings, GatewayConfig, LoopSettings, ZenohSettings
from railobs_gateway.gateway import Gateway
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
LINE = 'omega_roller_radps = { frame = "RigRoller", signal = "RollerSpeed" }'
ROLLER_ID = 0x102


def _mapping(folder: Path, entry: str) -> Path:
    text = shipped_mapping_path().read_text(encoding="utf-8")
    assert LINE in text
    (folder / "railobs.mapping.toml").write_text(
        text.replace(LINE, LINE.replace(" }", f"{entry} }}"), 1), encoding="utf-8"
    )
    shutil.copy(ROOT / "dbc" / "railobs.dbc", folder / "railobs.dbc")
    return folder / "railobs.mapping.toml"


class _Frames(can.Listener):
    def __init__(self) -> None:
        self.messages: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.messages.append(msg)


def _stale_roller_ticks(mapping_path: Path, gap_s: float) -> tuple[int, int]:
    """Ticks the roller frame is flagged stale when every tenth of a second it goes silent
    for ``gap_s`` (from 0.2 s: before its first frame, it is stale whatever its timeout), and
    the ticks counted."""
    path = resolve("paper1-case1")
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = 3.0
    recorded = _Frames()
    with can.Bus(interface="virtual", channel="timeouts-rig") as bus:
        RigEmulator(parse_scenario(document, source=str(path)), bus, speed=50.0,
                    listener=recorded).run(threading.Event())  # fmt: skip
    start = recorded.messages[0].timestamp
    kept = [
        m
        for m in recorded.messages
        if not (m.arbitration_id == ROLLER_ID and (m.timestamp - start) % 0.1 < gap_s)
    ]
    config = GatewayConfig(
        bus=BusSettings(interface="virtual", channel="timeouts", mapping=str(mapping_path)),
        loop=LoopSettings(rate_hz=500.0),
        zenoh=ZenohSettings(enabled=False),
    )
    stale = ticks = 0
    with can.Bus(interface="virtual", channel="timeouts") as bus:
        gateway = Gateway(config, bus)
        health = gateway.core.parts.health
        bit = 1 << list(load_mapping(mapping_path).status_frames).index("RigRoller")

        def count(t_s: float, name: str, estimate: object) -> None:
            nonlocal stale, ticks
            ticks += t_s > 0.2  # the replay's clock starts at 0
            stale += t_s > 0.2 and bool(health.stale & bit)

        gateway._on_estimates = count
        gateway.replay(kept)
    return stale, ticks


def test_a_channel_with_a_timeout_of_its_own_is_stale_only_after_it(tmp_path: Path) -> None:
    (tmp_path / "own").mkdir()
    (tmp_path / "frames").mkdir()
    own, ticks = _stale_roller_ticks(_mapping(tmp_path / "own", ", timeout_ms = 50"), 0.03)
    by_frame, _ = _stale_roller_ticks(_mapping(tmp_path / "frames", ""), 0.03)
    assert ticks > 1000 and own == 0  # 30 ms silences within its 50 ms, over 2.8 s of ticks
    assert by_frame > 100  # the frame's own 2 ms cycle: stale in every silence


def test_a_timeout_on_an_output_is_a_named_error(tmp_path: Path) -> None:
    text = shipped_mapping_path().read_text(encoding="utf-8")
    out = 'omega_roller_radps = { frame = "GwVehicleSpeed", signal = "EstRollerSpeed" }'
    assert out in text
    (tmp_path / "railobs.mapping.toml").write_text(
        text.replace(out, out.replace(" }", ", timeout_ms = 50 }")), encoding="utf-8"
    )
    shutil.copy(ROOT / "dbc" / "railobs.dbc", tmp_path / "railobs.dbc")
    with pytest.raises(ConfigError) as caught:
        load_mapping(tmp_path / "railobs.mapping.toml")
    assert caught.value.key.endswith("outputs.omega_roller_radps.timeout_ms")
