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
