"""Any running-gear mapping check-mapping accepts starts the gateway and the rig, and the rig's
log through it replays in the gateway to what ``railobs eval`` of that log gives, to 1e-9.

The mappings are drawn around the shipped one: each input's gear scale and sign and offset,
"not available" codes, protection signals in Motorola notation, a tolerance for lost frames.
Hypothesis draws a few, deterministically (each is a rig run, a replay and an evaluation)."""

from __future__ import annotations

import argparse
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from replay_and_eval import replayed_and_evaluated

from railobs.canbus.database import load_database
from railobs.canbus.mapping import shipped_mapping_path
from railobs_gateway.cli import check_mapping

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
    _, replayed, evaluated = replayed_and_evaluated(path, folder, SECONDS)
    np.testing.assert_allclose(replayed, evaluated, atol=1e-9, rtol=0)
    shutil.rmtree(folder)
