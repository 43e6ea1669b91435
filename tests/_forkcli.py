"""A fork server for the test suite's blocking CLI calls: the same command, minus the imports.

Each ``linkadapt`` subprocess of the suite spends one to five seconds importing the same
modules (Optuna, SQLAlchemy, pandas, torch, SB3) before it does its few milliseconds of work;
over the suite that was most of ``make test``'s time. The server imports them once, then forks
one child per call. The child is a real process with its own pid, its own stdin, stdout and
stderr (the caller's pipes, passed over a Unix socket), its own working directory and
environment, its exit code, and an ordinary interpreter shutdown (atexit handlers, finalizers:
SQLite connections close as they do after ``python -m linkadapt``). It runs
``linkadapt.study.cli.main`` as ``python -m linkadapt`` does.

What a child cannot reproduce is interpreter start-up itself, so ``conftest.run_cli_in``
sends only calls with the default environment here: a call with extra variables (a
``PYTHONPATH`` hook, ``LINKADAPT_*`` settings read at import) and every ``start_cli`` process
(the ones tests signal and kill) still start a fresh interpreter. ``LINKADAPT_TEST_FORK=0``
turns the server off.

The server runs one Python thread (a ``select`` loop) and runs no computation, so forking it
is safe: its only other threads are OpenBLAS's idle pool, which OpenBLAS re-creates after a
fork.
"""

from __future__ import annotations

import gc
import json
import os
import select
import selectors
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
import traceback
from typing import Any

#: Imported once by the server: what nearly every CLI call would import again. SBX comes in
#: through the product's own loader (it sets XLA's one-thread flag before JAX loads); JAX
#: starts no thread until its backend first runs, which the server never does.
PRELOAD = ("linkadapt.study.cli", "linkadapt.study.run", "linkadapt.study.evidence",
           "linkadapt.analysis._plots", "optuna", "optuna.artifacts", "sqlalchemy", "pandas",
           "scipy.stats", "torch", "torch._dynamo", "stable_baselines3", "sb3_contrib",
           "psycopg2")

_HEADER = struct.Struct("!I")


def _read_exact(sock: socket.socket, n: int, first: bytes = b"") -> bytes:
    data = bytearray(first)
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("fork server: request cut short")
        data += chunk
    return bytes(data)


def _preload() -> dict[str, str]:
    """Import ``PRELOAD``; return the environment variables that sets (XLA's one-thread flag,
    which ``sbx_classes`` writes): a child gets them back as defaults, as a fresh process that
    loads SBX gets them. The BLAS thread counts are the child's own ``main`` to set."""
    import importlib

    before = dict(os.environ)
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    try:
        from linkadapt.study.agents._sb3 import sbx_classes

        sbx_classes()
    except Exception:  # no SBX installed: its tests skip or fail on their own
        pass
    return {k: v for k, v in os.environ.items() if before.get(k) != v}


def serve(path: str) -> int:
    """Serve calls on the Unix socket ``path`` until stdin closes; return only in a forked
    child, with the exit code its interpreter must end with.

    A request is one message (length, JSON of cwd, argv and env) with the caller's stdin,
    stdout and stderr attached; the server answers ``exit N`` once the child ended. ``kill``
    from the caller, or the caller hanging up before that, kills the child's process group.
    """
    defaults = _preload()
    # A child's interpreter shutdown would otherwise collect (so touch, so copy) every object
    # the preload made: two seconds a call. Frozen, they are left alone.
    gc.collect()
    gc.freeze()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    children: dict[int, socket.socket] = {}
    killed: set[int] = set()  # killed, not yet reaped: their callers' sockets stay readable
    while True:
        watched = [c for pid, c in children.items() if pid not in killed]
        ready, _, _ = select.select([listener, sys.stdin, *watched], [], [], 0.02)
        _report_ended(children)
        killed &= children.keys()
        if sys.stdin in ready and not os.read(sys.stdin.fileno(), 1):  # the suite ended
            for pid in children:
                _kill(pid)
            listener.close()
            shutil.rmtree(os.path.dirname(path), ignore_errors=True)
            return 0
        for pid, conn in list(children.items()):
            if conn in ready:  # "kill", or the caller hung up (its timeout, its Ctrl-C)
                _kill(pid)
                killed.add(pid)
        if listener not in ready:
            continue
        got = _accept(listener)
        if got is None:
            continue
        conn, req, fds = got
        try:
            pid = os.fork()
        except OSError:
            traceback.print_exc()
            _close(conn, fds)
            continue
        if pid == 0:
            listener.close()
            for c in (conn, *children.values()):
                c.close()
            try:
                return _child(req, fds, defaults)
            except SystemExit:
                raise
            except BaseException:  # as a fresh interpreter reports an uncaught exception
                traceback.print_exc()
                return 1
        _close(None, fds)
        children[pid] = conn


def _accept(listener: socket.socket) -> tuple[socket.socket, dict[str, Any], list[int]] | None:
    """One request, or None (logged) when it is malformed or its caller went away."""
    conn, fds = None, []
    try:
        conn, _ = listener.accept()
        conn.settimeout(30)
        msg, fds, _, _ = socket.recv_fds(conn, 65536, 3)
        if len(fds) != 3 or len(msg) < _HEADER.size:
            raise ConnectionError(f"fork server: a request without its 3 streams ({len(fds)})")
        (size,) = _HEADER.unpack(msg[:_HEADER.size])
        req = json.loads(_read_exact(conn, _HEADER.size + size, msg)[_HEADER.size:])
        conn.settimeout(None)
        return conn, req, fds
    except Exception:
        traceback.print_exc()
        _close(conn, fds)
        return None


def _report_ended(children: dict[int, socket.socket]) -> None:
    while children:
        pid, status = os.waitpid(-1, os.WNOHANG)
        if pid == 0:
            return
        conn = children.pop(pid, None)
        if conn is None:
            continue
        try:
            conn.sendall(f"exit {os.waitstatus_to_exitcode(status)}\n".encode())
        except OSError:  # the caller gave up
            pass
        conn.close()


def _close(conn: socket.socket | None, fds: list[int]) -> None:
    for fd in fds:
        os.close(fd)
    if conn is not None:
        conn.close()


def _kill(pid: int) -> None:
    """The child and what it started (its own process group, as ``setpgid`` made it)."""
    for kill in (os.killpg, os.kill):
        try:
            kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _child(req: dict[str, Any], fds: list[int], defaults: dict[str, str]) -> int:
    os.setpgid(0, 0)  # so a timeout's kill reaches its workers too
    for fd, target in zip(fds, (0, 1, 2), strict=True):
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    for k, v in defaults.items():
        os.environ.setdefault(k, v)
    sys.argv = [sys.executable, *req["argv"]]
    from linkadapt.study.cli import main

    return main(req["argv"])


class ForkServer:
    """One server per test process, started on first use; ``run`` is ``subprocess.run``'s
    (rc, stdout, stderr) for ``python -m linkadapt ARGV``."""

    def __init__(self) -> None:
        import tempfile

        self.folder = tempfile.mkdtemp(prefix="linkadapt-forkcli-")
        self.path = os.path.join(self.folder, "sock")
        here = os.path.dirname(os.path.abspath(__file__))
        code = (f"import sys; sys.path.insert(0, {here!r}); import _forkcli; "
                f"sys.path.remove({here!r}); sys.exit(_forkcli.serve({self.path!r}))")
        # its own tracebacks (a malformed request) go to a log file, read on failure
        self.log = os.path.join(self.folder, "server.log")
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=log, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 180)
        if not ready or self.proc.stdout.readline() != "ready\n":  # type: ignore[union-attr]
            self.proc.kill()
            raise RuntimeError(f"the test fork server did not start: {self._log_tail()}")

    def _log_tail(self) -> str:
        try:
            with open(self.log) as f:
                return f.read()[-2000:]
        except OSError:
            return "(no log)"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        if self.alive():
            self.proc.stdin.close()  # type: ignore[union-attr]
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        shutil.rmtree(self.folder, ignore_errors=True)

    def run(self, cwd: str, argv: list[str], env: dict[str, str],
            timeout: float) -> tuple[int, str, str]:
        if not self.alive():
            raise RuntimeError(f"the test fork server died: {self._log_tail()}")
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(self.path)
            body = json.dumps({"cwd": str(cwd), "argv": argv, "env": env}).encode()
            socket.send_fds(sock, [_HEADER.pack(len(body)) + body], [0, out_w, err_w])
            for fd in (out_w, err_w):
                os.close(fd)
            out_w = err_w = -1
            return self._collect(sock, out_r, err_r, timeout, argv)
        except BaseException:
            try:  # whatever ended the wait (a timeout, Ctrl-C): the child must not outlive it
                sock.sendall(b"kill\n")
            except OSError:
                pass
            raise
        finally:
            for fd in (out_r, err_r, out_w, err_w):
                if fd >= 0:
                    os.close(fd)
            sock.close()

    @staticmethod
    def _collect(sock: socket.socket, out_r: int, err_r: int, timeout: float,
                 argv: list[str]) -> tuple[int, str, str]:
        """Both pipes to their end (every holder closed them: the child and its workers) and
        the child's exit code."""
        chunks: dict[int, list[bytes]] = {out_r: [], err_r: [], sock.fileno(): []}
        sel = selectors.DefaultSelector()
        for fd in chunks:
            sel.register(fd, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        try:
            while sel.get_map():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise subprocess.TimeoutExpired(argv, timeout)
                for key, _ in sel.select(min(left, 1.0)):
                    data = os.read(key.fd, 65536)
                    if data:
                        chunks[key.fd].append(data)
                    else:
                        sel.unregister(key.fd)
        finally:
            sel.close()
        answer = b"".join(chunks[sock.fileno()]).decode().split()
        if len(answer) != 2 or answer[0] != "exit":
            raise RuntimeError(f"the test fork server answered {answer!r} for {argv}")
        # as subprocess.run(text=True) reads them: universal newlines
        out, err = (b"".join(chunks[fd]).decode().replace("\r\n", "\n").replace("\r", "\n")
                    for fd in (out_r, err_r))
        return int(answer[1]), out, err

