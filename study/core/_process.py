"""This process's identity: the host name in worker tags, and whether a PID is alive.
"""

from __future__ import annotations

import os
import socket


def host_name() -> str:
    """This machine's name in worker tags; ``LINKADAPT_HOSTNAME`` overrides it.

    Set it when several machines share one host name (containers, cloned VMs): the reaper of
    dead workers trusts a tag ``HOST:PID`` only on the host that wrote it.
    """
    return os.environ.get("LINKADAPT_HOSTNAME", "").strip() or socket.gethostname()


def host_tag() -> str:
    return f"{host_name()}:{os.getpid()}"


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def process_start(pid: int) -> int | None:
    """When process ``pid`` started, in clock ticks since boot (``/proc/PID/stat`` field 22);
    None where there is no /proc or no such process.

    A PID alone does not name a process: it is reused after the process ends (PID 1 in every
    container, a recycled PID after a restart). (PID, start) does.
    """
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces or ')': split after it.
    fields = stat[stat.rfind(b")") + 2:].split()
    try:
        return int(fields[19])
    except (IndexError, ValueError):
        return None


def same_process_alive(pid: int, start: int | None) -> bool:
    """Whether the process that was ``pid`` (started at ``start``) still runs on this host.

    With no recorded ``start`` only the PID can be checked (``pid_alive``).
    """
    if not pid_alive(pid):
        return False
    if start is None:
        return True
    now = process_start(pid)
    return now is None or now == start
