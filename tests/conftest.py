"""Shared fixtures: the ``linkadapt`` CLI as a subprocess, and a PostgreSQL database per test.

``run_cli`` / ``cli_in`` / ``cli_process`` calls and ``start_cli`` processes (the ones a test
signals or kills, the kill-point script included) run in a child of this test process's fork
server (tests/_forkcli.py), which saves each of them the seconds of imports a fresh interpreter
spends; tests/test_forkcli.py checks that such a call leaves what a fresh one leaves. A call
with an environment variable outside ``FORKABLE_ENV`` (one read at start-up or import, or one
this file does not know) starts a fresh interpreter; ``LINKADAPT_TEST_FORK=0`` turns the server
off.

Temporary folders (``tmp_path`` and every temporary file of the CLI) are in memory when
``/dev/shm`` is a tmpfs and ``TMPDIR`` is not set (``LINKADAPT_TEST_TMPFS=0`` keeps them on
disk): see ``pytest_configure``.

``pg_url`` creates a fresh database on the server at ``LINKADAPT_TEST_PG`` (default
``postgresql://postgres@127.0.0.1:5432/test``) and drops it afterwards. Where the role may not
create databases it falls back to the ``test`` database itself; tests then keep to study names
holding their ``uid`` (see ``study_name``), and those studies are deleted afterwards. With no
server answering, every test that asks for ``pg_url`` is skipped, saying why.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from linkadapt.study.storage import trial_attrs

ROOT = Path(__file__).resolve().parents[1]
PG_SERVER = os.environ.get("LINKADAPT_TEST_PG", "postgresql://postgres@127.0.0.1:5432/test")

CliResult = tuple[int, str, str]

#: ``python KILLER ARGS`` runs the real CLI in a process that SIGKILLs itself at the point named
#: by ``KILL_AT`` (tests/hooks/killpoints.py): precise kill points, no test hook in the product.
KILLER = str(ROOT / "tests" / "hooks" / "killpoints.py")
#: The folder whose ``sitecustomize`` stalls every trial's training (the ``stall`` fixture).
HOOKS = ROOT / "tests" / "hooks"
#: ``python RACER URL STUDY ACTION FOLDER``: one racer of the ``race`` fixture.
RACER = str(HOOKS / "race.py")

#: Variables a CLI call may get and still run in the fork server: the product reads them when
#: it runs, not at import (the host name, the kill point), or the forked child does with them
#: what start-up does (``PYTHONPATH`` = ``HOOKS``: their ``sitecustomize``, tests/_forkcli.py).
FORKABLE_ENV = frozenset({"LINKADAPT_HOSTNAME", "KILL_AT", "KILL_NTH", "LINKADAPT_STALL_DIR",
                          "LINKADAPT_STALL_RELEASE", "PYTHONPATH"})
#: Free memory /dev/shm must have for the suite's temporary folders to go there.
_TMPFS_MIN_FREE = 2 << 30


def pytest_configure(config: pytest.Config) -> None:
    """Temporary folders in memory (a tmpfs), where ``TMPDIR`` is not set.

    The suite's studies commit to SQLite and append to journals thousands of times, and every
    commit waits for an fsync: milliseconds each on this machine's disk (over 20 ms when other
    runs write too), nothing on a tmpfs. The tests check what the product writes and in which
    order, never what survives a power cut, so memory changes no outcome. xdist's workers and
    every CLI process inherit the variable; pytest numbers its folders per run there as in
    /tmp, so concurrent runs do not meet.
    """
    if os.environ.get("TMPDIR") or os.environ.get("LINKADAPT_TEST_TMPFS", "1") == "0":
        return
    shm = Path("/dev/shm")
    try:
        with open("/proc/mounts") as f:
            tmpfs = any(line.split()[1:3] == [str(shm), "tmpfs"] for line in f)
        st = os.statvfs(shm)
    except OSError:
        return
    if tmpfs and os.access(shm, os.W_OK) and st.f_bavail * st.f_frsize >= _TMPFS_MIN_FREE:
        import tempfile

        os.environ["TMPDIR"] = str(shm)
        tempfile.tempdir = None  # gettempdir() reads TMPDIR again




def cli_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a CLI subprocess: no debug tracebacks, no host-name override."""
    env = dict(os.environ)
    env.pop("LINKADAPT_DEBUG", None)
    env.pop("LINKADAPT_HOSTNAME", None)
    env.update(extra or {})
    return env


def cli_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "linkadapt", *map(str, args)]


_FORK: list[Any] = []  # this test process's fork server (tests/_forkcli.py), once started
_FORK_LOCK = threading.Lock()


def _fork_server() -> Any:
    """The fork server, started on first use (and again if it died: its log says why)."""
    with _FORK_LOCK:
        if not _FORK or not _FORK[0].alive():
            import atexit

            if str(ROOT / "tests") not in sys.path:
                sys.path.insert(0, str(ROOT / "tests"))
            from _forkcli import ForkServer

            if _FORK:
                _FORK.pop().close()
            _FORK.append(ForkServer())
            atexit.register(_FORK[0].close)
        return _FORK[0]


def _forks(env: dict[str, str] | None) -> bool:
    """Whether a call with these extra variables runs in the fork server."""
    if os.environ.get("LINKADAPT_TEST_FORK", "1") == "0":
        return False
    env = env or {}
    return set(env) <= FORKABLE_ENV and env.get("PYTHONPATH", str(HOOKS)) == str(HOOKS)


def run_cli_in(cwd: Path, *args: str, env: dict[str, str] | None = None,
               timeout: float = 180) -> CliResult:
    """Run ``python -m linkadapt ARGS`` in ``cwd``; return (exit code, stdout, stderr).

    The call runs in a child of the fork server (tests/_forkcli.py: the same process, minus
    seconds of imports); one with a variable outside ``FORKABLE_ENV``, or with
    ``LINKADAPT_TEST_FORK=0`` set, in a fresh interpreter.
    """
    if _forks(env):
        return _fork_server().run(str(cwd), [str(a) for a in args], cli_env(env), timeout)
    p = subprocess.run(cli_command(*args), cwd=cwd, env=cli_env(env), capture_output=True,
                       text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def cli_process(cwd: Path, *args: str, env: dict[str, str] | None = None,
                timeout: float = 300) -> subprocess.CompletedProcess:
    """``run_cli_in`` as a ``CompletedProcess`` (``returncode``, ``stdout``, ``stderr``)."""
    rc, out, err = run_cli_in(cwd, *args, env=env, timeout=timeout)
    return subprocess.CompletedProcess(cli_command(*args), rc, out, err)


def start_cli_in(cwd: Path, *args: str, env: dict[str, str] | None = None,
                 argv: list[str] | None = None, new_session: bool = False) -> subprocess.Popen:
    """Start the CLI (or ``argv``) in the background, stdout and stderr captured as text.

    ``new_session`` puts it in its own session and process group, so ``os.killpg`` reaches its
    workers. The CLI, or ``argv`` = ``[sys.executable, KILLER, ...]``, runs in the fork server
    (a ``ForkedProcess``: ``Popen``'s methods, the real pid, its own process group) when
    ``_forks(env)``; any other ``argv`` in a fresh interpreter.
    """
    script = None
    if argv is not None and argv[:2] == [sys.executable, KILLER]:
        script, args = KILLER, tuple(argv[2:])
    if (argv is None or script) and _forks(env):
        return _fork_server().start(str(cwd), [str(a) for a in args], cli_env(env),
                                    script=script, session=new_session)
    return subprocess.Popen(argv or cli_command(*args), cwd=cwd, env=cli_env(env),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=new_session)


@pytest.fixture
def run_cli(tmp_path: Path) -> Callable[..., CliResult]:
    """``run_cli(*args, env=None, timeout=180) -> (rc, stdout, stderr)``, cwd = tmp_path."""

    def run(*args: str, env: dict[str, str] | None = None, timeout: float = 180) -> CliResult:
        return run_cli_in(tmp_path, *args, env=env, timeout=timeout)

    return run


@pytest.fixture(scope="session")
def cli_in() -> Callable[..., CliResult]:
    """``cli_in(cwd, *args, env=None, timeout=180)``: ``run_cli`` with an explicit cwd, for
    module-scoped fixtures."""
    return run_cli_in


@pytest.fixture
def start_cli(tmp_path: Path) -> Callable[..., subprocess.Popen]:
    """``start_cli(*args, env=None, argv=None, new_session=False) -> Popen``, cwd = tmp_path.

    Processes still running at teardown are killed (with their group, if they have one).
    """
    procs: list[tuple[subprocess.Popen, bool]] = []

    def start(*args: str, env: dict[str, str] | None = None, argv: list[str] | None = None,
              new_session: bool = False) -> subprocess.Popen:
        p = start_cli_in(tmp_path, *args, env=env, argv=argv, new_session=new_session)
        procs.append((p, new_session))
        return p

    yield start
    for p, group in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=30)
        if group:  # stray workers of a killed group
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


@pytest.fixture
def uid() -> str:
    return uuid.uuid4().hex[:10]


@pytest.fixture
def study_name(uid: str) -> str:
    """A study name unique to this test (and run), safe to use on a shared database."""
    return f"t-{uid}"


def _pg_connect(url: str):  # noqa: ANN202
    psycopg2 = pytest.importorskip("psycopg2", reason="psycopg2 is not installed (test extra)")
    try:
        return psycopg2.connect(url, connect_timeout=3)
    except psycopg2.OperationalError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        pytest.skip(f"no PostgreSQL server answers at {url.split('@')[-1]} ({first})")


@pytest.fixture
def pg_url(uid: str) -> str:
    """URL of a fresh, empty PostgreSQL database (or the shared one, see the module doc)."""
    import psycopg2

    con = _pg_connect(PG_SERVER)
    con.autocommit = True
    db = f"linkadapt_t_{uid}"
    try:
        with con.cursor() as cur:
            cur.execute(f'CREATE DATABASE "{db}"')
        url, fresh = f"{PG_SERVER.rsplit('/', 1)[0]}/{db}", True
    except psycopg2.Error:
        url, fresh = PG_SERVER, False
    try:
        yield url
    finally:
        if fresh:
            with con.cursor() as cur:
                cur.execute(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)')
        else:
            import optuna

            from linkadapt.study.storage._open import open_storage

            storage = open_storage(url)
            for s in optuna.get_all_study_summaries(storage):
                if uid in s.study_name:
                    optuna.delete_study(study_name=s.study_name, storage=storage)
        con.close()


@pytest.fixture(params=["sqlite", "journal",
                        pytest.param("postgres", marks=pytest.mark.postgres)])
def any_storage(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """The URL of an empty storage of each kind in turn: SQLite, a journal, PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 's.db'}"
    if request.param == "journal":
        return str(tmp_path / "s.log")
    return request.getfixturevalue("pg_url")


@pytest.fixture
def race() -> Callable[..., list[dict[str, Any]]]:
    """``race(n, url, study, action, folder)``: n processes (tests/hooks/race.py) that do
    ``action`` on the study at the same instant (all ready, then one start signal through
    their stdin); their JSON outcomes, in start order."""

    def run(n: int, url: str, study: str, action: str, folder: Path) -> list[dict[str, Any]]:
        procs = [subprocess.Popen([sys.executable, RACER, url, study, action, str(folder)],
                                  cwd=ROOT, env=cli_env(), stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(n)]
        try:
            for p in procs:
                if p.stdout.readline() != "ready\n":  # type: ignore[union-attr]
                    raise AssertionError(p.communicate(timeout=60))
            for p in procs:  # the start signal, as close together as two writes
                p.stdin.write("go\n")  # type: ignore[union-attr]
                p.stdin.flush()  # type: ignore[union-attr]
            outs = [p.communicate(timeout=120) for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.communicate()
        for p, (_, err) in zip(procs, outs, strict=True):
            assert p.returncode == 0, err
        return [json.loads(out) for out, _ in outs]

    return run

# --- real trained studies shared by modules: built once per worker ----------------------

#: Modules whose tests share a session fixture (the value names it), so the scheduler
#: (``pytest_xdist_make_scheduler``) keeps them on one xdist worker: it builds it once.
SHARED_SCOPES = {
    "tests/study/test_rejudge.py": "sac_block_seeds",
    "tests/study/test_scenarios_doc.py": "sac_block_seeds",
}


def pytest_xdist_make_scheduler(config: pytest.Config, log: Any) -> Any:
    """``--dist loadscope`` (one module on one worker, so its module-scoped fixtures are built
    once) with the modules of ``SHARED_SCOPES`` in one scope each."""
    if config.getoption("dist", None) != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class SharedScopes(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            module = nodeid.split("::", 1)[0]
            return SHARED_SCOPES.get(module) or super()._split_scope(nodeid)

    return SharedScopes(config, log)


@pytest.fixture(scope="session")
def sac_block_seeds(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """(storage URL, root) of tests/study/_seeded.py's two conditioned SAC seed studies of the
    scenario plan on block fading: every test that reads them, in any module of
    ``SHARED_SCOPES``, reads one build. No test changes their storage or their results
    folder (a test that would makes its own)."""
    if str(ROOT / "tests" / "study") not in sys.path:
        sys.path.insert(0, str(ROOT / "tests" / "study"))
    from _seeded import seed_sac_block

    root = tmp_path_factory.mktemp("sac-block-seeds")
    return seed_sac_block(root), root


# --- study checks shared by tests/study, as fixtures: ``load_trials``, ``check_exact`` ---

FEASIBLE_FRACTION = 0.9  # the default scenario's; tests here keep it
REF_FILES = ("episodes.csv", "bursts.csv", "metrics.json", "trial.json", "model.json")


def _load_trials(url: str, name: str) -> list:
    import optuna

    from linkadapt.study.storage._open import open_storage

    study = optuna.load_study(study_name=name, storage=open_storage(url))
    return study.get_trials(deepcopy=False)


def params_key(t: Any) -> tuple:
    return tuple(sorted(t.params.items()))


def _check_exact(trials: list[Any], n: int, folder: Path, test_episodes: int,
                 files: tuple[str, ...] = REF_FILES) -> None:
    """Exactly n COMPLETE, distinct numbers and configurations, every artifact in place.

    ``files`` default to a reference trial's; the same params may appear twice only where one
    trial is the re-queued retry of the other (a failed attempt).
    """
    import pandas as pd
    from optuna.trial import TrialState

    from linkadapt.study.artifacts._folder import COMPLETE_MARKER, PARTIAL_GLOB
    from linkadapt.study.evidence._status import verify_trial

    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    running = {t.number for t in trials if t.state == TrialState.RUNNING}
    assert len(complete) == n, [(t.number, t.state.name) for t in trials]
    assert len({t.number for t in trials}) == len(trials), "duplicated trial number"
    assert len({params_key(t) for t in complete}) == n, "a configuration completed twice"
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    by_params: dict[tuple, list] = {}
    for t in trials:
        if t.params:
            by_params.setdefault(params_key(t), []).append(t)
    for group in by_params.values():
        for t in group[1:]:
            assert trial_attrs(t).get("retry_of") in {g.number for g in group}, group
    for t in complete:
        adir = Path(trial_attrs(t)["artifact_dir"])
        assert adir.is_absolute() and adir.parent == folder, adir
        for f in files:
            assert (adir / f).is_file(), (adir, f)
        assert json.loads((adir / "trial.json").read_text())["number"] == t.number
        assert len(pd.read_csv(adir / "episodes.csv")) == test_episodes
        json.loads((adir / "metrics.json").read_text())
        assert (adir / COMPLETE_MARKER).is_file(), adir
        # What the storage says is what the trial measured (its own metrics.json).
        assert verify_trial(t, FEASIBLE_FRACTION) == [], t.number
    assert not list(folder.glob(PARTIAL_GLOB)), "partial folder left"
    for p in folder.glob("trial-*"):  # no folder of a trial that did not complete
        assert int(p.name[len("trial-"):]) in {t.number for t in complete} | running, p




@pytest.fixture
def load_trials() -> Callable[[str, str], list]:
    """``load_trials(storage_url, study_name)``: every trial of the study."""
    return _load_trials


@pytest.fixture
def check_exact() -> Callable[..., None]:
    """``check_exact(trials, n, artifact_folder, test_episodes, files=REF_FILES)``."""
    return _check_exact


# --- a training stall at a known point, for kill and interrupt tests ---------------------



@pytest.fixture
def stall(tmp_path: Path) -> Callable[[], tuple[dict[str, str], Callable[[int], None]]]:
    """``env, wait = stall()``: run the CLI with ``env`` and every trial's training stalls
    (in every worker process, via tests/hooks/sitecustomize.py) after a tenth of its QL steps or
    100 SB3 steps, until a file ``tmp_path / "_release"`` exists (then it trains on to its
    end); ``wait(n, proc)`` returns once n trials are stalled there. A kill, a Ctrl-C or a
    delete then lands mid-training whatever the machine's speed."""
    marks = tmp_path / "_stalled"
    marks.mkdir()

    def make() -> tuple[dict[str, str], Callable[..., None]]:
        env = {"LINKADAPT_STALL_DIR": str(marks),
               "LINKADAPT_STALL_RELEASE": str(tmp_path / "_release"),
               "PYTHONPATH": str(HOOKS)}

        def wait(n: int, proc: subprocess.Popen | None = None, timeout: float = 120) -> None:
            import time

            deadline = time.monotonic() + timeout
            while len(list(marks.iterdir())) < n:
                assert time.monotonic() < deadline, "no trial reached its training"
                if proc is not None:
                    assert proc.poll() is None, proc.communicate()
                time.sleep(0.05)

        return env, wait

    return make


@pytest.fixture
def tmpfs(tmp_path: Path) -> Callable[[str], Path]:
    """``tmpfs(size) -> Path``: a real tmpfs of ``size`` (``"64k"``) mounted in tmp_path,
    for full-disk cases (needs root / CAP_SYS_ADMIN; skipped otherwise), unmounted after."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        mnt = tmp_path / f"tmpfs-{len(mounted)}"
        mnt.mkdir()
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({p.stderr.strip() or p.returncode})")
        mounted.append(mnt)
        return mnt

    yield mount
    for mnt in mounted:
        subprocess.run(["umount", "-l", str(mnt)], check=False)
