"""Every input a user can get wrong gives a named error and exit status 2, never a traceback.

The commands run in this process (their ``main``), so each case costs milliseconds; the
message must name what to fix: the file, the key, the variable or the option.
"""

from __future__ import annotations

import json
import logging
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from toml_text import toml_value

from railobs import cli as railobs_cli
from railobs.canbus.codec import FrameEncoder
from railobs.canbus.database import load_database
from railobs.config import MAX_TOML_BYTES, ConfigError, load_toml, positive_seconds
from railobs.exit_status import EXIT_BAD_INPUT
from railobs_gateway import cli as gateway_cli
from railobs_gateway.config import load_config
from railobs_sim.scenario import load_scenario, parse_scenario, resolve

DATABASE = load_database()
FUZZ_DIR = Path(tempfile.mkdtemp(prefix="railobs-fuzz-"))


def _exit_status(argv: list[str]) -> int:
    try:
        return gateway_cli.main(argv)
    except SystemExit as stop:  # argparse's own errors
        return int(stop.code or 0)


@pytest.mark.parametrize(
    ("content", "says"),
    [
        (b"\xff\xfe\x00binary", "not UTF-8 text (byte 0xff at offset 0)"),
        (b"[loop]\nrate_hz = \xe9\n", "not UTF-8 text (byte 0xe9 at offset 17)"),
        (b"[loop\n", "not valid TOML"),
    ],
)
def test_a_config_that_is_not_utf8_toml_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, says: str
) -> None:
    path = tmp_path / "gateway.toml"
    path.write_bytes(content)
    assert _exit_status(["self-check", "--config", str(path)]) == EXIT_BAD_INPUT
    assert f"{path}: {says}" in capsys.readouterr().err


def test_a_byte_order_mark_is_read_past(tmp_path: Path) -> None:
    path = tmp_path / "gateway.toml"
    path.write_bytes(b"\xef\xbb\xbf[loop]\nrate_hz = 400.0\n")
    assert load_config(path, environment={}).loop.rate_hz == 400.0
    scenario = tmp_path / "scenario.toml"
    scenario.write_bytes(b"\xef\xbb\xbf" + resolve("paper1-case1").read_bytes())
    assert load_scenario(scenario).settings.scenario.duration_s > 0


def test_an_endless_file_is_refused_before_it_is_read_whole() -> None:
    with pytest.raises(ConfigError, match=f"larger than {MAX_TOML_BYTES} bytes"):
        load_toml(Path("/dev/zero"))


def test_a_bad_environment_value_is_blamed_on_its_variable() -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(None, environment={"RAILOBS_RATE_HZ": "99999"})
    assert (caught.value.source, caught.value.key) == ("RAILOBS_RATE_HZ", "loop.rate_hz")
    with pytest.raises(ConfigError) as caught:
        load_config(None, overrides={"loop.rate_hz": 99999.0}, environment={})
    assert caught.value.source == "command line"


def test_a_misspelled_variable_is_said_with_its_likely_name(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with caplog.at_level(logging.WARNING):
        load_config(None, environment={"RAILOBS_RATEHZ": "100"})
    assert "RAILOBS_RATEHZ is not a variable of ours" in caplog.text
    assert "did you mean RAILOBS_RATE_HZ?" in caplog.text


def test_the_receive_buffer_has_an_upper_bound(tmp_path: Path) -> None:
    path = tmp_path / "gateway.toml"
    path.write_text("[bus]\nreceive_buffer_bytes = 100000000000000\n", encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(path, environment={})
    assert caught.value.key == "bus.receive_buffer_bytes"


@pytest.mark.parametrize("duration", ["-1", "0", "nan", "inf", "soon"])
def test_a_duration_must_be_positive_seconds(
    duration: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _exit_status(["--duration", duration, "-i", "virtual"]) == EXIT_BAD_INPUT
    assert "argument --duration" in capsys.readouterr().err
    assert _exit_status(["monitor", "--duration", duration]) == EXIT_BAD_INPUT


def test_a_monitor_record_into_a_missing_folder_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = tmp_path / "missing" / "samples.jsonl"
    assert _exit_status(["monitor", "--record", str(record), "--duration", "1"]) == EXIT_BAD_INPUT
    assert f"--record {record}: No such file or directory" in capsys.readouterr().err


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_as_a_config_file_give_a_config_or_a_named_error(data: bytes) -> None:
    path = FUZZ_DIR / "gateway.toml"
    path.write_bytes(data)
    try:
        load_config(path, environment={})
    except ConfigError as error:
        assert error.source == str(path)


@given(st.text(max_size=20))
def test_positive_seconds_takes_only_finite_positive_numbers(text: str) -> None:
    try:
        value = positive_seconds(text)
    except ValueError:
        return
    assert value > 0 and value != float("inf")


ZENOH_KEYS = [
    "enabled", "mode", "vehicle", "unit", "listen", "connect", "publish_rate_hz", "priority",
    "express", "congestion_control",
]  # fmt: skip
KEYS = {
    "bus": ["interface", "channel", "bitrate", "receive_buffer_bytes", "typo_s"],
    "loop": ["rate_hz", "time_scale", "max_input_age_s", "measurement_lag_s", "rate_khz"],
    "zenoh": [*ZENOH_KEYS, "config_file"],
    "plant": ["name", "parameter_file"],
}
SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.one_of(st.integers(-5, 5), st.text(max_size=4)), max_size=3),
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(sorted(KEYS)),
        st.lists(st.tuples(st.integers(0, 4), SCALARS), max_size=4),
        max_size=4,
    )
)
def test_any_values_under_the_configs_keys_give_a_config_or_a_named_error(
    tables: dict[str, list[tuple[int, object]]],
) -> None:
    lines = []
    for table, entries in tables.items():
        lines.append(f"[{table}]")
        keys = KEYS[table]
        chosen = {keys[index % len(keys)]: value for index, value in entries}
        lines += [f"{key} = {toml_value(value)}" for key, value in chosen.items()]
    path = FUZZ_DIR / "structured.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    try:
        load_config(path, environment={})
    except ConfigError as error:
        assert error.source == str(path)


def _candump_lines(frames: int, start_s: float = 1.0) -> list[str]:
    """``frames`` wheel-speed frames 2 ms apart, as candump -L writes them."""
    encoder = FrameEncoder(DATABASE)
    lines = []
    for k in range(frames):
        frame_id, data = encoder.encode("RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0})
        lines.append(f"({start_s + 0.002 * k:.6f}) vcan0 {frame_id:03X}#{data.hex().upper()}")
    return lines


def _both_readers(path: Path) -> list[int]:
    """The exit status of the gateway's replay and of railobs eval, over the log at ``path``."""
    eval_argv = ["eval", str(path), "--scenario", "paper1-case1", "--observer", "ekf-pe"]
    return [_exit_status(["replay", str(path)]), railobs_cli.main(eval_argv)]


@pytest.mark.parametrize(
    ("name", "content", "says"),
    [
        ("garbage.blf", b"garbage, not a BLF", "not a readable CAN log"),
        ("empty.blf", b"", "not a readable CAN log"),
        ("random.blf", bytes(range(256)) * 12, "not a readable CAN log"),
        ("random.asc", bytes(range(256)) * 12, "not a readable CAN log"),
        ("random.log", bytes(range(256)) * 12, "not a readable CAN log"),
        ("empty.log", b"", "holds no CAN frame"),
        ("backwards.log", "\n".join(_candump_lines(3)[::-1]) + "\n", "frame 2: its time 1.002"),
        (
            "jump.log",
            "\n".join([*_candump_lines(2), *_candump_lines(2, start_s=1e8)]) + "\n",
            "frame 3: 1e+08 s after the previous frame",
        ),
    ],
)
def test_a_log_that_cannot_be_evaluated_is_named_with_its_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: str | bytes, says: str
) -> None:
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    assert _both_readers(path) == [EXIT_BAD_INPUT, EXIT_BAD_INPUT]
    err = capsys.readouterr().err
    assert err.count(f"{path}: {says}") == 2, err


def test_a_last_line_cut_mid_write_is_skipped_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    lines = _candump_lines(101)
    path = tmp_path / "cut.log"
    path.write_text("\n".join(lines[:100]) + "\n" + lines[100][:20], encoding="utf-8")
    with caplog.at_level(logging.WARNING):
        assert _both_readers(path) == [0, 0]
    assert f"{path}: the last line is cut mid-write: skipped" in caplog.text
    assert "frames received 100" in capsys.readouterr().out  # the replay's count


def _scenario_with(name: str, table: str, key: str, value: object) -> ConfigError:
    document = tomllib.loads(resolve(name).read_text(encoding="utf-8"))
    target = document
    for part in table.split("."):
        target = target.setdefault(part, {})
    target[key] = value
    with pytest.raises(ConfigError) as caught:
        parse_scenario(document, source="edited.toml")
    return caught.value


@pytest.mark.parametrize(
    ("table", "key", "value", "named"),
    [
        ("simulation", "step_s", 1e-12, "simulation.step_s"),
        ("simulation", "output_rate_hz", 10000.0, None),  # fine: 18 s at 10 kHz
        ("command", "motor_torque_nm", [0.0, 0.0, 1e30], "command.motor_torque_nm"),
        ("plant", "mass_kg", 1e300, "plant.mass_kg"),
    ],
)
def test_a_scenario_beyond_what_can_run_is_named_before_it_runs(
    table: str, key: str, value: object, named: str | None
) -> None:
    name = "paper3-case2" if key in ("mass_kg", "motor_torque_nm") else "paper1-case1"
    if named is None:
        document = tomllib.loads(resolve(name).read_text(encoding="utf-8"))
        document[table][key] = value
        parse_scenario(document, source="edited.toml")
        return
    error = _scenario_with(name, table, key, value)
    assert error.source == "edited.toml" and error.key.startswith(named), error


def test_a_run_of_more_steps_than_can_be_kept_is_named() -> None:
    document = tomllib.loads(resolve("paper1-case1").read_text(encoding="utf-8"))
    document["scenario"]["duration_s"] = 3600.0
    document["simulation"]["step_s"] = 1e-4  # fine for 18 s; 36 million steps for an hour
    with pytest.raises(ConfigError, match=r"3\.6e\+07 steps; at most 5e\+06") as caught:
        parse_scenario(document, source="edited.toml")
    assert caught.value.key == "simulation.step_s"


@pytest.mark.parametrize(
    ("key", "value", "said"),
    [
        ("vehicle", "*", "one non-empty Zenoh key chunk"),
        ("unit", "gear/1", "one non-empty Zenoh key chunk"),
        ("prefix", "", "one non-empty Zenoh key chunk"),
        ("vehicle", "rig?", "one non-empty Zenoh key chunk"),
        ("listen", ["tls/127.0.0.1:7447"], "tls and quic need certificates: give them in"),
        ("connect", ["127.0.0.1:7447"], "expected tcp or udp/HOST:PORT"),
        ("listen", ["tcp/127.0.0.1"], "expected tcp or udp/HOST:PORT"),
        ("priority", "urgent", "expected one of real_time, interactive_high,"),
        ("congestion_control", "BLOCK", "expected one of block, drop, got 'BLOCK'"),
    ],
)
def test_zenoh_names_and_endpoints_are_checked_before_a_start(
    tmp_path: Path, key: str, value: object, said: str
) -> None:
    """A gateway with vehicle '*' answered every other gateway's health check; a tls
    endpoint ended the start in a traceback."""
    path = tmp_path / "gateway.toml"
    path.write_text(f"[zenoh]\n{key} = {json.dumps(value)}\n", encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(path, environment={})
    assert f"zenoh.{key}" in str(caught.value) and said in str(caught.value)


@pytest.mark.parametrize(
    ("content", "said"),
    [
        (None, "cannot be read: No such file or directory"),
        (b"\xff\xfe{ mode: 1 }", "not UTF-8 text"),
        (b"{ transport: { lnk: {} } }", "unknown field `lnk`"),
        (b"{ mode: ", "zenoh.config_file"),
    ],
)
def test_a_zenoh_configuration_file_zenoh_cannot_take_is_named_before_a_start(
    tmp_path: Path, content: bytes | None, said: str
) -> None:
    zenoh_file = tmp_path / "zenoh.json5"
    if content is not None:
        zenoh_file.write_bytes(content)
    path = tmp_path / "gateway.toml"
    path.write_text(f'[zenoh]\nconfig_file = "{zenoh_file}"\n', encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(path, environment={})
    assert caught.value.key == "zenoh.config_file" and said in str(caught.value)
    assert ".rs:" not in str(caught.value)  # Zenoh's source location is not the user's


def test_a_tls_endpoint_is_taken_with_a_zenoh_configuration_file(tmp_path: Path) -> None:
    zenoh_file = tmp_path / "zenoh.json5"
    zenoh_file.write_text("{ transport: { link: { tls: { enable_mtls: true } } } }\n")
    path = tmp_path / "gateway.toml"
    path.write_text(
        f'[zenoh]\nlisten = ["tls/127.0.0.1:7447"]\nconfig_file = "{zenoh_file}"\n',
        encoding="utf-8",
    )
    assert load_config(path, environment={}).zenoh.listen == ("tls/127.0.0.1:7447",)


def test_a_zenoh_endpoint_that_cannot_be_opened_fails_the_self_check_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It passed the config check and the self-check, and the start ended in a traceback."""
    path = tmp_path / "gateway.toml"
    path.write_text('[zenoh]\nlisten = ["tcp/203.0.113.7:7447"]\n', encoding="utf-8")  # not ours
    assert _exit_status(["self-check", "--config", str(path)]) == EXIT_BAD_INPUT
    said = capsys.readouterr().err
    assert "zenoh: could not open a peer session listening on tcp/203.0.113.7:7447" in said
    assert "Traceback" not in said


def test_a_time_constant_documented_as_never_may_be_inf_and_nothing_else_may(
    tmp_path: Path,
) -> None:
    """``belief_return_s = inf`` (a pure integral) was documented and then refused."""
    from railobs.observers import load_tuned_file

    path = tmp_path / "tuned.toml"
    path.write_text('observer = "ekf-pe"\n[tuning]\nbelief_return_s = inf\n', encoding="utf-8")
    assert load_tuned_file(path)[1].belief_return_s == float("inf")
    for value, key in (("-inf", "belief_return_s"), ("inf", "mu_max")):
        path.write_text(f'observer = "ekf-pe"\n[tuning]\n{key} = {value}\n', encoding="utf-8")
        with pytest.raises(ConfigError, match="expected a finite number"):
            load_tuned_file(path)


def test_a_config_error_crosses_a_process_boundary_whole() -> None:
    """A sweep's worker raises it; the pool pickles it back to the parent."""
    import pickle

    from railobs.config import ConfigError

    error = pickle.loads(pickle.dumps(ConfigError("case.toml", "track.mu0", "must be > 0")))
    assert (error.source, error.key, str(error)) == (
        "case.toml", "track.mu0", "case.toml: track.mu0: must be > 0",
    )  # fmt: skip


def test_a_config_files_paths_are_its_own_folders_and_a_missing_one_is_named(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "rig"
    folder.mkdir()
    (folder / "bus.mapping.toml").write_bytes(
        (Path(__file__).resolve().parents[2] / "dbc" / "railobs.mapping.toml").read_bytes()
    )
    config = folder / "gateway.toml"
    config.write_text('[bus]\nmapping = "bus.mapping.toml"\n', encoding="utf-8")
    assert load_config(config).bus.mapping == str(folder / "bus.mapping.toml")
    config.write_text('[bus]\nmapping = "elsewhere.toml"\n', encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(config)
    assert caught.value.key == "bus.mapping" and "no such file" in caught.value.message


def test_a_gateway_on_the_virtual_bus_that_hears_nothing_says_why(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import threading

    from railobs_gateway import launch

    class Silent:
        class counters:  # noqa: N801 - the gateway's attribute
            received = 0

    monkeypatch.setattr(launch, "VIRTUAL_SILENCE_S", 0.01)
    with caplog.at_level(logging.WARNING):
        launch._silence_on_virtual(Silent(), load_config(None), threading.Event())  # type: ignore[arg-type]
    assert "virtual bus" in caplog.text and "this process's own" in caplog.text
