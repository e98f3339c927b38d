"""What a fuzzer tries on the readers: a named error or a clean result, never another exception.

Each reader gets bytes or values it was not written for: a shipped scenario with one value
replaced (by a number of any size, a string, a list, a table), a tuned file the same way, a
candump log of lines assembled from valid and invalid parts, and frames of any id and length
for the codec. A :class:`~railobs.config.ConfigError` or a
:class:`~railobs.logcheck.LogError` names what is wrong; anything else escaping is a defect.
Sizes are bounded by the readers themselves (steps, samples, allocations), which the
scenario cases below would otherwise turn into a hang.
"""

from __future__ import annotations

import math
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toml_text import toml_text

from railobs.canbus.codec import FrameDecoder, Reading, Rejection
from railobs.canbus.database import load_database
from railobs.canbus.mapping import shipped_mapping
from railobs.config import ConfigError
from railobs.logcheck import LogError, checked_frames
from railobs.observers import load_tuned_file
from railobs_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
FUZZ_DIR = Path(tempfile.mkdtemp(prefix="railobs-fuzz-readers-"))
SHIPPED = tomllib.loads((ROOT / "sim" / "scenarios" / "paper1-case1.toml").read_text())
TUNED = tomllib.loads((ROOT / "docs" / "tuned" / "ekf-pe.toml").read_text())
DATABASE = load_database()
CHANNEL_MAPS = shipped_mapping().plants

VALUES = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=False, allow_infinity=True),  # TOML writes inf, and no NaN we'd read back
    st.text(max_size=6),
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), max_size=4),
    st.just({}),
)


def _leaves(table: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """The dotted paths of every value in ``table`` (a table's values, not the table)."""
    paths = []
    for key, value in table.items():
        if isinstance(value, dict):
            paths += _leaves(value, (*prefix, key))
        else:
            paths.append((*prefix, key))
    return paths


def _replaced(table: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    head, *rest = path
    copy = dict(table)
    copy[head] = _replaced(table[head], tuple(rest), value) if rest else value
    return copy


SCENARIO_PATHS = _leaves(SHIPPED)
TUNED_PATHS = _leaves(TUNED)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(SCENARIO_PATHS), VALUES)
def test_a_scenario_with_any_value_anywhere_loads_or_names_its_key(
    path: tuple[str, ...], value: Any
) -> None:
    file = FUZZ_DIR / "scenario.toml"
    file.write_text(toml_text(_replaced(SHIPPED, path, value)), encoding="utf-8")
    try:
        load_scenario(file)
    except ConfigError as error:
        assert error.source == str(file)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(TUNED_PATHS), VALUES)
def test_a_tuned_file_with_any_value_anywhere_loads_or_names_its_key(
    path: tuple[str, ...], value: Any
) -> None:
    file = FUZZ_DIR / "tuned.toml"
    file.write_text(toml_text(_replaced(TUNED, path, value)), encoding="utf-8")
    try:
        load_tuned_file(file)
    except ConfigError as error:
        assert error.source == str(file)


STAMPS = st.one_of(
    st.floats(0.0, 1e4, allow_nan=False).map(lambda t: f"{t:.6f}"),
    st.sampled_from(["-1.0", "nan", "inf", "1e300", "", "x", "0.000001"]),
)
IDS = st.one_of(st.integers(0, 0x7FF).map(lambda i: f"{i:03X}"),
                st.sampled_from(["", "G00", "1FFFFFFFF", "-1", "100"]))  # fmt: skip
DATA = st.one_of(
    st.binary(max_size=8).map(lambda b: b.hex().upper()),
    st.sampled_from(["", "0", "ZZ", "R", "00" * 64, "#", "0102030405060708090A"]),
)
LINES = st.builds(lambda t, i, d: f"({t}) vcan0 {i}#{d}", STAMPS, IDS, DATA) | st.text(max_size=12)


@settings(max_examples=200, deadline=None)
@given(st.lists(LINES, max_size=6))
def test_a_candump_log_of_any_lines_reads_or_names_its_frame(lines: list[str]) -> None:
    file = FUZZ_DIR / "fuzz.log"
    file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    try:
        frames = list(checked_frames(lambda: can.LogReader(file), file))
    except LogError as error:
        assert str(file) in str(error)
    else:
        assert all(math.isfinite(frame.timestamp) for frame in frames)


DECODER = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=64), st.floats(-1e9, 1e9))
def test_a_frame_of_any_id_and_bytes_decodes_or_is_rejected_with_a_reason(
    frame_id: int, data: bytes, time_s: float
) -> None:
    result = DECODER.decode(frame_id, data, time_s)
    assert isinstance(result, Reading | Rejection)
    if isinstance(result, Reading):
        assert all(math.isfinite(v) for v in result.values)
