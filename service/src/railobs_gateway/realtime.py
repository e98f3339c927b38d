"""A real-time host's settings, applied once before the loop starts: CPU affinity, locked memory,
``SCHED_FIFO``.

Linux scheduling policies and affinities are per thread and inherited by the threads a thread
starts: applied on the loop's thread before it starts the receiver and the publishers, they
hold for all of them. Each is off by default (``[realtime]``); one the host refuses stops
start-up as a :class:`~railobs_gateway.config.StartError` naming the key and what the host
needs (a systemd unit's ``CPUAffinity``, ``LimitMEMLOCK``, ``LimitRTPRIO`` or
``CPUSchedulingPolicy``: ``docker/railobs-gateway.service``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

from railobs_gateway.config import RealtimeSettings
from railobs_gateway.errors import StartError

MCL_CURRENT, MCL_FUTURE = 1, 2


def _mlockall() -> int:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``: 0, or the errno it failed with."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    return 0 if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0 else ctypes.get_errno()


def apply(settings: RealtimeSettings) -> list[str]:
    """Apply ``settings`` to the calling thread (and the threads it starts from now on); what
    was applied, for the start-up log."""
    applied = []
    if settings.cpus:
        try:
            os.sched_setaffinity(0, settings.cpus)
        except OSError as error:
            raise StartError(
                f"realtime.cpus = {list(settings.cpus)}: {error.strerror}; this process may run "
                f"on CPUs {sorted(os.sched_getaffinity(0))}"
            ) from None
        applied.append(f"CPUs {list(settings.cpus)}")
    if settings.lock_memory:
        error_number = _mlockall()
        if error_number:
            raise StartError(
                f"realtime.lock_memory: mlockall failed: {os.strerror(error_number)}; the locked "
                "memory limit must cover the process (LimitMEMLOCK=infinity in the unit)"
            )
        applied.append("memory locked")
    if settings.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(settings.priority))
        except PermissionError:
            raise StartError(
                f"realtime.priority = {settings.priority}: SCHED_FIFO is not allowed here; it "
                "needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority (LimitRTPRIO= "
                "in the unit)"
            ) from None
        applied.append(f"SCHED_FIFO {settings.priority}")
    return applied
