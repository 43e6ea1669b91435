"""``linkadapt`` command line: a thin layer over the library APIs of envs, study and analysis.

One module per command group: ``_study`` (run, status, delete, demo), ``_evidence`` (report,
evidence, results, compare, judge), ``_tools`` (evaluate, scenario, dashboard); ``_args`` holds
the options they share.

Every user error ends in one line on stderr and a non-zero exit; set ``LINKADAPT_DEBUG=1`` to
see the traceback of an unexpected one.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence

from linkadapt.study.core import LinkadaptError, one_line

from . import _evidence, _study, _tools

#: One BLAS/OpenMP thread per process unless the user set one: with two workers on two cores,
#: more would oversubscribe them.
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every other user error
        raise LinkadaptError(message)


def build_parser() -> argparse.ArgumentParser:
    from linkadapt.study.core import __version__

    p = _Parser(prog="linkadapt", description=__doc__.splitlines()[0].replace("``", ""))
    p.add_argument("--version", action="version", version=f"linkadapt {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    for add in (_tools.add_evaluate, _tools.add_scenario, _study.add_run, _study.add_status,
                _study.add_trials,
                _evidence.add_report, _study.add_delete, _evidence.add_evidence,
                _evidence.add_results, _evidence.add_rejudge, _evidence.add_compare,
                _evidence.add_judge, _evidence.add_robustness,
                _tools.add_dashboard, _study.add_demo):
        add(sub)
    return p


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone: Linux polls such a pipe as
    POLLERR. It tells stdout's state, not where the error came from: a broken pipe to a
    worker or a server while stdout is fine stays a real error; one that meets a closed
    stdout too is taken for the reader's exit. A socket on stdout (POLLHUP) stays an error."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poll.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def one_blas_thread() -> None:
    """Give this process and the workers it starts one BLAS thread, unless the user chose.

    The variables reach the worker processes, which read them as they load numpy. This
    process loaded numpy (and its BLAS pool) when ``linkadapt`` was imported, before any
    variable could be set, so its own pool is cut at run time to what the workers get: the
    OpenBLAS or MKL variable, whichever BLAS numpy carries. Only a speed matter: without
    threadpoolctl, or with a value the BLAS would ignore too, the pool is left alone."""
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")
    try:
        from threadpoolctl import ThreadpoolController

        limits = {"openblas": int(os.environ["OPENBLAS_NUM_THREADS"]),
                  "mkl": int(os.environ["MKL_NUM_THREADS"])}
    except (ImportError, ValueError):
        return
    pools = ThreadpoolController()
    for api, n in limits.items():
        pools.select(internal_api=api).limit(limits=max(n, 1))


def main(argv: Sequence[str] | None = None) -> int:
    from linkadapt.envs import ConfigError
    from linkadapt.study.storage import redact

    def _terminate(signum: int, frame: object) -> None:  # a scheduler's stop, like Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    try:
        one_blas_thread()
        from linkadapt.study.run import quiet_worker_process

        quiet_worker_process()  # the CLI's own process: no Optuna INFO lines or warnings
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (LinkadaptError, ConfigError) as e:
        print(f"linkadapt: error: {one_line(redact(str(e)))}", file=sys.stderr)
        return getattr(e, "exit_code", 2)
    except KeyboardInterrupt:
        print("linkadapt: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # never a traceback for the user; the cause in one line
        if isinstance(e, BrokenPipeError) and _stdout_closed():
            # `linkadapt ... | head`: the reader has what it wanted. Exit as a command killed
            # by SIGPIPE would (128 + 13), without a word, and flush nothing to the closed pipe.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 141
        if os.environ.get("LINKADAPT_DEBUG"):
            raise
        msg = str(e).splitlines()[0] if str(e) else ""
        print(f"linkadapt: error: {type(e).__name__}: {one_line(redact(msg))}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
