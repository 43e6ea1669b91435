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

The server is single-threaded (a ``select`` loop), so forking it is safe.
"""

from __future__ import annotations

import gc
import json
import os
import select
import selectors
import socket
import struct
import subprocess
import sys
import time
from typing import Any

#: Imported once by the server: what nearly every CLI call would import again. JAX (through
#: SBX) starts no thread at import, only when its backend first runs, so a fork after the
#: import is safe; the server never runs it.
PRELOAD = ("linkadapt.study.cli", "linkadapt.study.run", "linkadapt.study.evidence",
           "linkadapt.analysis", "optuna", "optuna.artifacts", "sqlalchemy", "pandas",
           "scipy.stats", "torch", "torch._dynamo", "stable_baselines3", "sb3_contrib",
           "matplotlib.pyplot", "psycopg2", "sbx")

_HEADER = struct.Struct("!I")


def _read_exact(sock: socket.socket, n: int, first: bytes = b"") -> bytes:
    data = bytearray(first)
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("fork server: request cut short")
        data += chunk
    return bytes(data)


def serve(path: str) -> int:
    """Serve calls on the Unix socket ``path`` until stdin closes; return only in a forked
    child, with the exit code its interpreter must end with."""
    import importlib

    import matplotlib

    matplotlib.use("Agg")  # as a CLI process without a display picks it
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    # A child's interpreter shutdown would otherwise collect (so touch, so copy) every object
    # the preload made: two seconds a call. Frozen, they are left alone, as in a fresh process
    # they would not exist.
    gc.collect()
    gc.freeze()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    children: dict[int, socket.socket] = {}
    while True:
        ready, _, _ = select.select([listener, sys.stdin], [], [], 0.02)
        while children:  # report every child that ended
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            conn = children.pop(pid)
            try:
                conn.sendall(f"exit {os.waitstatus_to_exitcode(status)}\n".encode())
            except OSError:  # the caller gave up (a timeout)
                pass
            conn.close()
        if sys.stdin in ready and not os.read(sys.stdin.fileno(), 1):  # the suite ended
            for pid in children:
                _kill(pid)
            listener.close()
            os.unlink(path)
            return 0
        if listener not in ready:
            continue
        conn, _ = listener.accept()
        msg, fds, _, _ = socket.recv_fds(conn, 65536, 3)
        (size,) = _HEADER.unpack(msg[:_HEADER.size])
        req = json.loads(_read_exact(conn, _HEADER.size + size, msg)[_HEADER.size:])
        pid = os.fork()
        if pid == 0:
            listener.close()
            conn.close()
            for conn_ in children.values():
                conn_.close()
            return _child(req, fds)
        for fd in fds:
            os.close(fd)
        conn.sendall(f"pid {pid}\n".encode())
        children[pid] = conn


def _kill(pid: int) -> None:
    try:
        os.kill(pid, 9)
    except ProcessLookupError:
        pass


def _child(req: dict[str, Any], fds: list[int]) -> int:
    for fd, target in zip(fds, (0, 1, 2), strict=True):
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    sys.argv = [sys.executable, *req["argv"]]
    try:
        from linkadapt.study.cli import main

        return main(req["argv"])
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 1


class ForkServer:
    """One server per test process, started on first use; ``run`` is ``subprocess.run``'s
    (rc, stdout, stderr) for ``python -m linkadapt ARGV``."""

    def __init__(self, folder: str) -> None:
        self.path = os.path.join(folder, "forkcli.sock")
        here = os.path.dirname(os.path.abspath(__file__))
        code = (f"import sys; sys.path.insert(0, {here!r}); import _forkcli; "
                f"sys.exit(_forkcli.serve({self.path!r}))")
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while not os.path.exists(self.path):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the test fork server did not start")
            time.sleep(0.05)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()  # type: ignore[union-attr]
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()

    def run(self, cwd: str, argv: list[str], env: dict[str, str],
            timeout: float) -> tuple[int, str, str]:
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(self.path)
            body = json.dumps({"cwd": str(cwd), "argv": argv, "env": env}).encode()
            socket.send_fds(sock, [_HEADER.pack(len(body)) + body], [0, out_w, err_w])
            os.close(out_w)
            os.close(err_w)
            out_w = err_w = -1
            stream = sock.makefile("r")
            pid = int(stream.readline().split()[1])
            out, err = self._drain(out_r, err_r, pid, timeout, argv)
            line = stream.readline()
            return int(line.split()[1]), out, err
        finally:
            for fd in (out_w, err_w):
                if fd >= 0:
                    os.close(fd)
            sock.close()

    @staticmethod
    def _drain(out_r: int, err_r: int, pid: int, timeout: float,
               argv: list[str]) -> tuple[str, str]:
        """Both pipes to their end (every holder closed them: the child and its workers)."""
        chunks: dict[int, list[bytes]] = {out_r: [], err_r: []}
        sel = selectors.DefaultSelector()
        for fd in chunks:
            sel.register(fd, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        try:
            while sel.get_map():
                left = deadline - time.monotonic()
                if left <= 0:
                    _kill(pid)
                    raise subprocess.TimeoutExpired(argv, timeout)
                for key, _ in sel.select(min(left, 1.0)):
                    data = os.read(key.fd, 65536)
                    if data:
                        chunks[key.fd].append(data)
                    else:
                        sel.unregister(key.fd)
        finally:
            sel.close()
            os.close(out_r)
            os.close(err_r)
        # as subprocess.run(text=True) reads them: universal newlines
        return tuple(b"".join(chunks[fd]).decode().replace("\r\n", "\n").replace("\r", "\n")
                     for fd in (out_r, err_r))  # type: ignore[return-value]
