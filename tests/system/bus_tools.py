"""What the system tests share: the tools they run, waiting on a condition, and candump.

Nothing here bounds a time the host could stretch: a wait is for a condition (a process is up,
a line has arrived) and its timeout only guards against a hang.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import can
from waiting import until

from railobs.canbus.database import load_database

BIN = Path(sys.executable).parent
IN_VM = os.environ.get("RAILOBS_IN_VM") == "1"
START_S = 300.0 if IN_VM else 60.0
"""How long a process may take to start (a guard against a hang, not a bound): in the VM,
importing NumPy, Numba and the compiled observers from their cache takes ~45 s, more when the
host is busy."""
PLUMBING_OBSERVER = '[[observers]]\nname = "ekf-pe"\n'
"""The observer of the tests about the bus, not the estimates: ekf-pe, whose compiled kernel
keeps the emulated guest's loop on time (ekf-mu's NumPy step, the default's, overran half its
ticks there: the inputs of a loop that late are rightly stale, and the load stays in the guest
for the tests after it)."""
STATUS_ID = load_database().get_message_by_name("GwStatus").frame_id
"""The gateway's status frame, on every bus (its own frames are railobs.dbc's)."""
PROBE_ID = 0x7F0
"""A frame no node of ours sends: the test's own, to see that candump is listening."""


def tool(name: str) -> str:
    found = shutil.which(name, path=str(BIN)) or shutil.which(name)
    assert found, f"{name} is not installed"
    return found


def wait_for(condition: Callable[[], object], timeout_s: float = START_S) -> bool:
    """:func:`waiting.until`, with the guard a process start needs here."""
    return until(condition, timeout_s, poll_s=0.2)


def parse_candump(lines: list[str]) -> list[tuple[float, int, bytes]]:
    """``(stamp, id, data)`` of candump ``-L`` lines (a CAN FD frame's: ``id##<flags><data>``)."""
    frames = []
    for line in lines:
        stamp, _, frame = line.split()
        frame_id, _, data = frame.partition("#")
        data = data[2:] if data.startswith("#") else data
        frames.append((float(stamp.strip("()")), int(frame_id, 16), bytes.fromhex(data)))
    return frames


class Candump:
    """``candump -L`` on ``channel`` (vcan0) into ``path``, seen listening before it is used.

    On entry the test sends :data:`PROBE_ID` frames until one is written, so no frame sent
    after that can be missed; :meth:`stop` waits for the lines it is told to expect before
    SIGINT (candump drops what it has not read when it stops). ``filters`` are candump's
    ``id:mask`` filters; the probe's is added.
    """

    def __init__(self, path: Path, filters: str | None = None, channel: str = "vcan0") -> None:
        self.path = path
        self.channel = channel
        self._interface = channel if filters is None else f"{channel},{filters},{PROBE_ID:03X}:7FF"
        self._process: subprocess.Popen[bytes] | None = None
        self._read_to = 0
        self._lines: list[str] = []
        self._by_id: dict[int, list[str]] = {}
        self._probed = False

    def __enter__(self) -> Candump:
        self.path.touch()
        with self.path.open("w") as out:
            self._process = subprocess.Popen(
                [tool("candump"), "-L", "-r", "4194304", self._interface], stdout=out
            )
        probe = can.Message(arbitration_id=PROBE_ID, data=b"\x00", is_extended_id=False)
        with can.Bus(interface="socketcan", channel=self.channel) as bus:
            listening = wait_for(lambda: bus.send(probe) or self._read() or self._probed, START_S)
        assert listening, "candump wrote nothing"
        return self

    def _read(self) -> None:
        """Take the complete lines written since the last call (the file is read once, not
        once a poll: in the emulated guest re-parsing it took the CPU the processes need)."""
        with self.path.open("rb") as handle:
            handle.seek(self._read_to)
            new = handle.read()
        complete = new[: new.rfind(b"\n") + 1]
        self._read_to += len(complete)
        for line in complete.decode().splitlines():
            frame_id = int(line.split()[2].split("#")[0], 16)
            if frame_id == PROBE_ID:
                self._probed = True
                continue
            self._lines.append(line)
            self._by_id.setdefault(frame_id, []).append(line)

    def lines(self) -> list[str]:
        """Every complete line written so far, the probes left out."""
        self._read()
        return list(self._lines)

    def lines_of(self, frame_id: int) -> list[str]:
        """The complete lines of one frame id written so far."""
        self._read()
        return list(self._by_id.get(frame_id, []))

    def stop(self, expected_lines: int = 0) -> None:
        wait_for(lambda: self._read() or len(self._lines) >= expected_lines)
        assert self._process is not None
        self._process.send_signal(signal.SIGINT)
        self._process.wait(timeout=30)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if self._process is not None and self._process.poll() is None:
            self._process.kill()
            self._process.wait(timeout=30)


def exit_counters(stderr: str) -> dict[str, Any]:
    """The counters of the gateway's last structured log line (its exit summary)."""
    reports = [json.loads(line) for line in stderr.splitlines() if line.startswith("{")]
    assert reports, stderr
    return reports[-1]["counters"]  # type: ignore[no-any-return]


def stale_bits(line: str) -> int:
    """``GwStatus.InputStale`` of a candump -L line."""
    data = bytes.fromhex(line.split("#")[1])
    return data[1] >> 4 | data[2] << 4


def status_frames(candump: Candump) -> list[tuple[float, int]]:
    """``(stamp, InputStale)`` of each GwStatus candump has written so far."""
    return [
        (float(line.split()[0].strip("()")), stale_bits(line))
        for line in candump.lines_of(STATUS_ID)
    ]


def fresh_since(candump: Candump, since: float) -> Callable[[], bool]:
    """Whether a GwStatus after ``since`` (wall clock) says every input is fresh."""
    return lambda: any(stamp > since and bits == 0 for stamp, bits in status_frames(candump))


def stale_since(candump: Candump, since: float) -> Callable[[], bool]:
    """Whether a GwStatus after ``since`` (wall clock) flags an input stale."""
    return lambda: any(stamp > since and bits != 0 for stamp, bits in status_frames(candump))
