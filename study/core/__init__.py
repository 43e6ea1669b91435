"""linkadapt.study.core — what every room of study/ needs: one-line user errors, the CLI's
table text, the installed version, a periodic beat thread, this process's identity (host
name and PID liveness), and tidying the folders it made. It imports nothing else of study/."""

from ._errors import LinkadaptError, PrunedTraining, TrialError, has_control, one_line
from ._format import fmt_value, key_value_table, table
from ._fs import remove_if_empty
from ._periodic import every
from ._process import host_name, host_tag, pid_alive, process_start, same_process_alive
from ._version import __version__

__all__ = [
    "LinkadaptError",
    "PrunedTraining",
    "TrialError",
    "__version__",
    "every",
    "fmt_value",
    "has_control",
    "host_name",
    "host_tag",
    "key_value_table",
    "one_line",
    "pid_alive",
    "process_start",
    "remove_if_empty",
    "same_process_alive",
    "table",
]
