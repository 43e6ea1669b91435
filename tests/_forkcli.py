"""A fork server for the test suite's blocking CLI calls: the same command, minus the imports.

Each ``linkadapt`` subprocess of the suite spends one to five seconds importing the same
modules (Optuna, SQLAlchemy, pandas, torch, SB3) before it does its few milliseconds of work;
over the suite that was most of ``make test``'s time. The server imports them once, then forks
one child per call. The child is a real process with its own pid, its own stdin, stdout and
stderr (the caller's pipes, passed over a Unix socket), its own working directory and
environment, its exit code, and the steps of interpreter shutdown a caller can see (threads
joined, atexit handlers, finalizers: SQLite connections close as they do after ``python -m
linkadapt``, streams flushed), not the module teardown that would copy every shared page
(``_finish``). It runs ``linkadapt.study.cli.main`` as ``python -m linkadapt`` does.

What a child cannot reproduce is interpreter start-up itself. It does what start-up would do
with the two things the suite passes at start: a ``PYTHONPATH`` folder goes on ``sys.path``
and its ``sitecustomize`` runs (the ``stall`` hook), and a script (tests/hooks/killpoints.py)
runs as ``__main__`` with its folder first on ``sys.path``. Every other variable is one the
product reads when it runs, not at import, or conftest sends the call to a fresh interpreter
(``conftest.FORKABLE_ENV`` lists the ones it forks with). ``ForkServer.start`` returns a
``ForkedProcess``: the background process tests signal and kill, with ``Popen``'s methods, its
real pid (the child's: lock owners and worker tags name it) and its own process group, or its
own session. ``LINKADAPT_TEST_FORK=0`` turns the server off.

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


def _preload(folder: str) -> dict[str, str]:
    """Import ``PRELOAD`` and open an SQLite storage once (in ``folder``); return the
    environment variables that sets (XLA's one-thread flag, which ``sbx_classes`` writes): a
    child gets them back as defaults, as a fresh process that loads SBX gets them. The BLAS
    thread counts are the child's own ``main`` to set.

    The first RDB storage a process opens loads Alembic's migration scripts and sets up
    SQLAlchemy's mappers: 0.25 s of CPU that every child opening a storage would pay again.
    Opened here, then disposed (no connection, no thread left to fork), it is paid once.
    """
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
    from linkadapt.study.storage import open_storage

    storage = open_storage(f"sqlite:///{os.path.join(folder, 'warm-up.db')}")
    storage.engine.dispose()
    del storage
    return {k: v for k, v in os.environ.items() if before.get(k) != v}


def serve(path: str) -> int:
    """Serve calls on the Unix socket ``path`` until stdin closes (a forked child never
    returns: it ends in ``_finish``).

    A request is one message (length, JSON of cwd, argv, env and optionally script and
    session) with the caller's stdin, stdout and stderr attached. The child answers ``pid N``
    once it has its process group, the server ``exit N`` once the child ended. ``kill`` from
    the caller, or the caller hanging up before that, kills the child's process group.
    """
    defaults = _preload(os.path.dirname(path))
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
            for c in children.values():
                c.close()
            try:
                code: object = _child(req, fds, defaults, conn)
            except SystemExit as e:
                code = e.code
            except BaseException:  # as a fresh interpreter reports an uncaught exception
                traceback.print_exc()
                code = 1
            _finish(code)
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


def _finish(code: object) -> None:
    """End a child as interpreter shutdown does, as far as anyone can see, and ``_exit``.

    Shutdown joins the threads that are not daemons, runs the ``atexit`` handlers (logging's,
    ``weakref.finalize``'s, loky's), collects the garbage (the child's own objects: its SQLite
    connections close, so WAL mode leaves no ``-wal`` file) and flushes the streams; then it
    tears every module down, which writes the reference count of every object the preload
    made, copying each page the fork shared: 0.4 s of CPU and 75,000 page faults a call,
    for nothing a caller sees. That last step is the one skipped.
    """
    import atexit
    import threading

    try:
        threading._shutdown()  # type: ignore[attr-defined]
        atexit._run_exitfuncs()
        gc.collect()
    except BaseException:
        traceback.print_exc()
        code = 1 if code in (0, None) else code
    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code & 0xFF
    else:  # sys.exit("message"): the message on stderr, status 1
        print(code, file=sys.stderr)
        status = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: what a fresh interpreter also loses
            pass
    os._exit(status)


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


def _child(req: dict[str, Any], fds: list[int], defaults: dict[str, str],
           conn: socket.socket) -> int:
    if req.get("session"):
        os.setsid()  # as Popen(start_new_session=True): its own session and process group
    else:
        os.setpgid(0, 0)  # so a timeout's kill reaches its workers too
    # The pid, once the group is made (as Popen returns only then); "exit" is the server's.
    try:
        conn.sendall(f"pid {os.getpid()}\n".encode())
    except OSError:  # the caller gave up already: the server kills this group
        pass
    conn.close()
    for fd, target in zip(fds, (0, 1, 2), strict=True):
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    for k, v in defaults.items():
        os.environ.setdefault(k, v)
    _start_up(req["env"].get("PYTHONPATH", ""))
    script = req.get("script")
    if script:  # ``python SCRIPT ARGV``: its folder first on sys.path, run as __main__
        import runpy

        sys.argv = [script, *req["argv"]]
        sys.path[0] = os.path.dirname(os.path.abspath(script))  # where -m had the cwd
        runpy.run_path(script, run_name="__main__")
        return 0
    sys.argv = [sys.executable, *req["argv"]]
    from linkadapt.study.cli import main

    return main(req["argv"])


def _start_up(pythonpath: str) -> None:
    """What interpreter start-up does with ``PYTHONPATH``: its folders on ``sys.path``, and the
    first ``sitecustomize`` found there imported (the ``stall`` hook)."""
    import importlib.util

    folders = [f for f in pythonpath.split(os.pathsep) if f]
    for i, folder in enumerate(folders):
        if folder not in sys.path:
            sys.path.insert(1 + i, folder)
    for folder in folders:
        path = os.path.join(folder, "sitecustomize.py")
        if os.path.isfile(path):
            spec = importlib.util.spec_from_file_location("sitecustomize", path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            sys.modules["sitecustomize"] = module
            spec.loader.exec_module(module)
            return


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
        rc = _exit_code(b"".join(chunks[sock.fileno()]))
        if rc is None:
            raise RuntimeError(f"the test fork server answered {chunks[sock.fileno()]!r} for "
                               f"{argv}")
        out, err = (_text(b"".join(chunks[fd])) for fd in (out_r, err_r))
        return rc, out, err

    def start(self, cwd: str, argv: list[str], env: dict[str, str], script: str | None = None,
              session: bool = False) -> ForkedProcess:
        """``python -m linkadapt ARGV`` (or ``python SCRIPT ARGV``) in the background."""
        if not self.alive():
            raise RuntimeError(f"the test fork server died: {self._log_tail()}")
        return ForkedProcess(self.path, cwd, argv, env, script, session)


def _text(data: bytes) -> str:
    """As ``subprocess`` reads a pipe with ``text=True``: universal newlines."""
    return data.decode().replace("\r\n", "\n").replace("\r", "\n")


def _exit_code(answer: bytes) -> int | None:
    """N of the server's ``exit N`` (after its ``pid N``), or None before it came."""
    words = answer.decode().split()
    if len(words) >= 2 and words[-2] == "exit":
        return int(words[-1])
    return None


class ForkedProcess:
    """A fork-server child in the background: ``subprocess.Popen(ARGS, stdout=PIPE,
    stderr=PIPE, text=True)``'s ``pid``, ``returncode``, ``stdout``, ``stderr``, ``poll``,
    ``wait``, ``communicate``, ``send_signal``, ``terminate`` and ``kill``.

    ``pid`` is the child's own, so a signal reaches the process itself (it cannot be a reused
    pid before the server reaped the child, and then ``returncode`` is known or the signal
    finds no process). Its exit code comes from the server, its parent: negative for a signal,
    as ``Popen`` has it. Dropping the handle while the child runs kills the child's group.
    """

    def __init__(self, server: str, cwd: str, argv: list[str], env: dict[str, str],
                 script: str | None, session: bool) -> None:
        self.args = [sys.executable, *([script] if script else ["-m", "linkadapt"]), *argv]
        self.returncode: int | None = None
        self.stdin = None
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self._sock.connect(server)
            body = json.dumps({"cwd": str(cwd), "argv": argv, "env": env, "script": script,
                               "session": session}).encode()
            socket.send_fds(self._sock, [_HEADER.pack(len(body)) + body], [0, out_w, err_w])
        except BaseException:
            for fd in (out_r, err_r):
                os.close(fd)
            self._sock.close()
            raise
        finally:
            for fd in (out_w, err_w):
                os.close(fd)
        self.stdout = open(out_r, encoding="utf-8")  # noqa: SIM115 (closed by communicate)
        self.stderr = open(err_r, encoding="utf-8")  # noqa: SIM115
        self._answer = b""
        self._fds = (out_r, err_r)
        self._read: dict[int, list[bytes]] = {out_r: [], err_r: []}
        self._open = {out_r, err_r}
        deadline = time.monotonic() + 180
        while not self._answer.endswith(b"\n"):  # "pid N"
            self._pump(deadline - time.monotonic())
            if time.monotonic() > deadline:
                raise RuntimeError("the test fork server never started the process")
        self.pid = int(self._answer.split()[1])

    def _pump(self, timeout: float) -> None:
        """Read what the server said within ``timeout`` s (the exit code, once known)."""
        if self.returncode is not None or self._sock.fileno() < 0:
            return
        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        if ready:
            data = self._sock.recv(4096)
            self._answer += data
            rc = _exit_code(self._answer) if data else None
            if not data and rc is None:
                raise RuntimeError(f"the test fork server hung up on {self.args}")
            if rc is not None:
                self.returncode = rc
                self._sock.close()

    def poll(self) -> int | None:
        self._pump(0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            left = 3600.0 if deadline is None else deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)  # type: ignore[arg-type]
            self._pump(min(left, 1.0))
        return self.returncode

    def communicate(self, input: str | None = None,  # noqa: A002 (Popen's name)
                    timeout: float | None = None) -> tuple[str, str]:
        """Both pipes to their end, then the exit; on a timeout what was read is kept for
        the next call, as ``Popen`` does."""
        if input:
            raise ValueError("a forked process has no stdin pipe")
        deadline = None if timeout is None else time.monotonic() + timeout
        sel = selectors.DefaultSelector()
        for fd in self._open:
            sel.register(fd, selectors.EVENT_READ)
        try:
            while sel.get_map():
                left = 3600.0 if deadline is None else deadline - time.monotonic()
                if left <= 0:
                    raise subprocess.TimeoutExpired(self.args, timeout)  # type: ignore[arg-type]
                for key, _ in sel.select(min(left, 1.0)):
                    data = os.read(key.fd, 65536)
                    if data:
                        self._read[key.fd].append(data)
                    else:
                        sel.unregister(key.fd)
                        self._open.discard(key.fd)
        finally:
            sel.close()
        self.wait(None if deadline is None else max(0.0, deadline - time.monotonic()))
        out, err = (_text(b"".join(self._read[fd])) for fd in self._fds)
        self.stdout.close()
        self.stderr.close()
        return out, err

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # it ended meanwhile
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def __enter__(self) -> ForkedProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        for f in (self.stdout, self.stderr):
            f.close()
        self.wait()

