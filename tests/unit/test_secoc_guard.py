"""The command guard: off by default, else only authentic, fresh commands at a bounded rate."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from railobs.config import ConfigError
from railobs_gateway.secoc import (
    Command,
    Refusal,
    SecOcGuard,
    command_mac,
    command_signals,
    read_key_file,
    write_key_file,
)

FRAME_ID = 0x300
KEY = bytes(range(16))
OTHER_KEY = bytes(range(1, 17))


def _frame(key: bytes, freshness: int, reset: bool = True, select: int = 5) -> tuple:  # type: ignore[type-arg]
    signals = command_signals(key, FRAME_ID, reset, select, freshness)
    return (
        bool(signals["Reset"]),
        signals["SelectObserver"],
        signals["Freshness"],
        signals["Mac"],
    )


def _guard(**kw: object) -> SecOcGuard:
    settings: dict = {"key": KEY, "max_per_s": 1000.0, "freshness_window": 1024, **kw}  # type: ignore[type-arg]
    return SecOcGuard(FRAME_ID, **settings)


def test_without_a_key_every_command_is_refused_as_off() -> None:
    guard = _guard(key=None)
    assert guard.check(*_frame(KEY, 1), now_s=0.0) == Refusal.OFF


def test_an_authentic_fresh_command_is_obeyed_and_its_replay_is_not() -> None:
    guard = _guard()
    frame = _frame(KEY, 1)
    assert guard.check(*frame, now_s=0.0) == Command(True, 5)
    assert guard.check(*frame, now_s=1.0) == Refusal.REPLAYED
    assert guard.check(*_frame(KEY, 2, reset=False, select=1), now_s=2.0) == Command(False, 1)


def test_a_wrong_key_or_a_changed_payload_fails_the_mac() -> None:
    guard = _guard()
    assert guard.check(*_frame(OTHER_KEY, 1), now_s=0.0) == Refusal.MAC
    reset, select, freshness, mac = _frame(KEY, 1, select=5)
    assert guard.check(reset, 1, freshness, mac, now_s=1.0) == Refusal.MAC  # select forged
    assert guard.check(reset, select, freshness, mac ^ 1, now_s=2.0) == Refusal.MAC


def test_the_freshness_wraps_past_its_16_bits_and_a_jump_beyond_the_window_is_stale() -> None:
    guard = _guard()
    for freshness in (65_534, 65_535, 65_536, 65_537):  # the frame carries 65534, 65535, 0, 1
        assert isinstance(guard.check(*_frame(KEY, freshness), now_s=freshness), Command)
    assert guard.check(*_frame(KEY, 65_537 + 2000), now_s=1e6) == Refusal.STALE


def test_at_most_max_per_s_commands_are_looked_at() -> None:
    guard = _guard(max_per_s=2.0)
    results = [guard.check(*_frame(KEY, n), now_s=0.01 * n) for n in range(1, 11)]
    assert results[:2] == [Command(True, 5)] * 2  # a second's worth at once
    assert results[2:] == [Refusal.RATE] * 8  # then 0.08 s: not yet time for another
    assert isinstance(guard.check(*_frame(KEY, 11), now_s=1.0), Command)


def test_the_last_freshness_survives_a_restart_in_its_file(tmp_path: Path) -> None:
    state = tmp_path / "freshness"
    assert isinstance(_guard(freshness_file=state).check(*_frame(KEY, 7), now_s=0.0), Command)
    restarted = _guard(freshness_file=state)
    assert restarted.check(*_frame(KEY, 7), now_s=1.0) == Refusal.REPLAYED
    assert isinstance(restarted.check(*_frame(KEY, 8), now_s=2.0), Command)


def test_the_mac_is_the_truncated_aes_cmac_of_the_documented_bytes() -> None:
    # RFC 4493's key and its AES-CMAC of an empty message give the construction's anchor:
    rfc_key = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
    from cryptography.hazmat.primitives import cmac
    from cryptography.hazmat.primitives.ciphers import algorithms

    signer = cmac.CMAC(algorithms.AES(rfc_key))
    signer.update(bytes.fromhex("0003") + bytes([0b1011]) + (258).to_bytes(8, "big"))
    expected = int.from_bytes(signer.finalize()[:3], "big")
    assert command_mac(rfc_key, 0x300, True, 5, 258) == expected


def test_a_key_file_others_can_read_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "gateway.key"
    write_key_file(path)
    assert len(read_key_file(path, "test")) == 16
    os.chmod(path, 0o644)
    with pytest.raises(ConfigError, match="others may read or write it"):
        read_key_file(path, "test")
    path.write_text("not hex\n", encoding="ascii")
    os.chmod(path, 0o600)
    with pytest.raises(ConfigError, match="expected 32 hex digits"):
        read_key_file(path, "test")
