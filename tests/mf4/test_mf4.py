"""ASAM MDF4 logs: the rig records one, `railobs eval` and the gateway's replay read it as they
read a candump log, the replay writes the estimates as one, and asammdf itself opens both.

A tier of its own (`make mf4-test`, last in `make test`): it installs the optional asammdf,
which python-can then imports with every `import can`."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import asammdf
import can
import numpy as np

from railobs.canbus.codec import FrameDecoder, Reading
from railobs.canbus.mapping import shipped_mapping
from railobs_sim.canlog import read_log
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import parse_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
DBC = ROOT / "dbc" / "railobs.dbc"
SECONDS = 2.0


class _Both(can.Listener):
    """Hands every frame to each of ``listeners``."""

    def __init__(self, *listeners: can.Listener) -> None:
        self._listeners = listeners

    def on_message_received(self, msg: can.Message) -> None:
        for listener in self._listeners:
            listener.on_message_received(msg)

    def stop(self) -> None:
        for listener in self._listeners:
            listener.stop()


def _record(folder: Path) -> tuple[Path, Path]:
    """Paper 1's rig for ``SECONDS``, logged at once as MDF4 and as a candump log (its
    times to the microsecond)."""
    with resolve("paper1-case1").open("rb") as file:
        document = tomllib.load(file)
    document["scenario"]["duration_s"] = SECONDS
    scenario = parse_scenario(document, source="paper1-case1")
    mf4, log = folder / "rig.mf4", folder / "rig.log"
    both = _Both(can.Logger(mf4), can.Logger(log))
    with can.Bus(interface="virtual", channel="mf4-record") as bus:
        RigEmulator(scenario, bus, speed=50.0, listener=both).run(threading.Event())
    both.stop()
    return mf4, log


def test_an_mf4_log_is_read_as_the_same_log_in_candump_form(tmp_path: Path) -> None:
    mf4, log = _record(tmp_path)
    from_mf4, from_log = read_log(mf4, "running-gear"), read_log(log, "running-gear")
    assert from_mf4.received == from_log.received > 0 and not from_mf4.rejected
    assert from_mf4.measurements.keys() == from_log.measurements.keys()
    for channel, measured in from_log.measurements.items():
        in_mf4 = from_mf4.measurements[channel]
        np.testing.assert_array_equal(in_mf4.value, measured.value, err_msg=channel)
        np.testing.assert_allclose(in_mf4.time_s, measured.time_s, atol=2e-6, err_msg=channel)


def test_eval_and_replay_read_an_mf4_log_and_the_estimates_go_out_as_mf4(tmp_path: Path) -> None:
    mf4, _ = _record(tmp_path)
    evaluated = subprocess.run(
        [str(BIN / "railobs"), "eval", str(mf4), "--scenario", "paper1-case1", "--observer",
         "ekf-mu", "--json"], capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads(evaluated.stdout)["finite"] is True
    estimates = tmp_path / "estimates.mf4"
    replayed = subprocess.run(
        [str(BIN / "railobs-gateway"), "replay", str(mf4), "--mf4", str(estimates)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert replayed.returncode == 0, replayed.stderr
    with asammdf.MDF(estimates) as written:
        speed = written.get("ekf-mu.omega_lr_radps")
        assert speed.unit == "rad/s" and len(speed.samples) > 0.9 * SECONDS * 500
        assert written.get("ekf-mu.omega_lr_radps.std").unit == "rad/s"
        assert set(np.unique(written.get("ekf-mu.omega_lr_radps.valid").samples)) <= {0, 1}
        assert abs(float(speed.samples[-1]) - float(speed.samples[0])) > 1.0  # it spins up


def test_asammdf_decodes_the_rigs_mf4_with_the_dbc_into_our_values(tmp_path: Path) -> None:
    mf4, _ = _record(tmp_path)
    with asammdf.MDF(mf4) as recorded:
        decoded = recorded.extract_bus_logging({"CAN": [(str(DBC), 0)]})
        roller = decoded.get("RollerSpeed")
    ours = FrameDecoder(shipped_mapping().database, shipped_mapping().plants["running-gear"])
    values = []
    for message in can.LogReader(mf4):
        reading = ours.decode(message.arbitration_id, bytes(message.data), 0.0)
        if isinstance(reading, Reading) and reading.frame == "RigRoller":
            values.append(reading.values[reading.channels.index("omega_roller_radps")])
    assert len(values) > 0.9 * SECONDS * 500
    np.testing.assert_allclose(roller.samples, values, atol=1e-9)
