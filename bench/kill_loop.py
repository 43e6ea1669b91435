"""``python -m bench.kill_loop``: the fault campaign's SIGKILL loops, as a tool that prints its
table. Not a test (it kills after random delays, on purpose) and not a timing.

For each storage (SQLite, journal, PostgreSQL when a server answers) and ``--jobs`` 1 and 2: a
study of ``--trials`` fbl-la trials is started in its own process group, SIGKILLed with its
workers after a random delay, resumed, killed again, ``--kills`` times, then resumed to its end.
Then: complete trials must be exactly the target, each with its own configuration, every
artifact in place and ``linkadapt status --verify`` clean (stored metrics = metrics.json).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

ARGS = ["--algo", "fbl-la", "--test-episodes", "200", "--set", "episode_slots=200",
        "--no-progress"]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "linkadapt", *args]


def _pg_url() -> str | None:
    try:
        import psycopg2
    except ImportError:
        return None
    server = os.environ.get("LINKADAPT_TEST_PG", "postgresql://postgres@127.0.0.1:5432/test")
    try:
        con = psycopg2.connect(server, connect_timeout=3)
    except psycopg2.Error:
        return None
    con.autocommit = True
    db = f"linkadapt_kill_{uuid.uuid4().hex[:8]}"
    with con.cursor() as cur:
        cur.execute(f'CREATE DATABASE "{db}"')
    con.close()
    return f"{server.rsplit('/', 1)[0]}/{db}"


def _drop(url: str) -> None:
    import psycopg2

    server, db = url.rsplit("/", 1)
    con = psycopg2.connect(f"{server}/postgres", connect_timeout=3)
    con.autocommit = True
    with con.cursor() as cur:
        cur.execute(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)')
    con.close()


def loop(storage: str, jobs: int, trials: int, kills: int, root: Path, rng: random.Random
         ) -> dict[str, object]:
    res = root / "res"
    run = ["run", "--storage", storage, "--study", "k", "--results", str(res), "--trials",
           str(trials), "--jobs", str(jobs), *ARGS]
    killed = 0
    for _ in range(kills):
        p = subprocess.Popen(_cli(*run), cwd=root, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(rng.uniform(1.5, 6.0))
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            killed += 1
        p.wait()
    end = subprocess.run(_cli(*run), cwd=root, capture_output=True, text=True)
    verify = subprocess.run(_cli("status", "--storage", storage, "--study", "k", "--verify",
                                 "--json"), cwd=root, capture_output=True, text=True)
    import optuna

    from linkadapt.study.storage import trial_attrs
    from linkadapt.study.storage._open import open_storage

    st = optuna.load_study(study_name="k", storage=open_storage(storage))
    done = [t for t in st.get_trials() if t.state.name == "COMPLETE"]
    configs = {tuple(sorted(t.params.items())) for t in done}
    missing = [t.number for t in done
               if not (Path(trial_attrs(t)["artifact_dir"]) / ".complete").is_file()]
    return {"kills": killed, "complete": len(done), "target": trials,
            "distinct": len(configs), "missing_folders": len(missing),
            "resume_rc": end.returncode, "verify_rc": verify.returncode}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("sqlite", "journal", "postgres"):
            for jobs in (1, 2):
                root = Path(tmp) / f"{kind}-{jobs}"
                root.mkdir()
                url = {"sqlite": f"sqlite:///{root / 's.db'}", "journal": str(root / "j.log"),
                       "postgres": _pg_url()}[kind]
                if url is None:
                    print(f"{kind}: no server answers; skipped", flush=True)
                    continue
                try:
                    r = loop(url, jobs, a.trials, a.kills, root, rng)
                finally:
                    if kind == "postgres":
                        _drop(url)
                ok = (r["complete"] == r["target"] == r["distinct"] and not r["missing_folders"]
                      and r["resume_rc"] == 0 and r["verify_rc"] == 0)
                rows.append((kind, jobs, r, ok))
                print(f"{kind:8} jobs={jobs}  kills={r['kills']}  complete={r['complete']}/"
                      f"{r['target']}  distinct configs={r['distinct']}  missing folders="
                      f"{r['missing_folders']}  resume rc={r['resume_rc']}  verify rc="
                      f"{r['verify_rc']}  {'OK' if ok else 'WRONG'}", flush=True)
    bad = [r for r in rows if not r[3]]
    print(f"{len(rows)} loops, {sum(r[2]['kills'] for r in rows)} SIGKILLs, "
          f"{len(bad)} with trials lost or wrong")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
