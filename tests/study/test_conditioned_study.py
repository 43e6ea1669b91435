"""``--agent conditioned`` end to end: one shared ω1-conditioned agent per study, built once,
never loaded half-written, evaluated by every trial at its own ω1."""

from __future__ import annotations

import json
import os
import queue
import sys
import threading
from pathlib import Path

import optuna
import pytest
from conftest import KILLER

from linkadapt.study.agents._conditioned import AGENT_FILE, SHARED_DIR
from linkadapt.study.artifacts._folder import COMPLETE_MARKER
from linkadapt.study.artifacts._hashes import sha256_file
from linkadapt.study.storage import shared_hashes, trial_attrs
from linkadapt.study.storage._open import open_storage

TEST_EPISODES = 10
FILES = ("episodes.csv", "bursts.csv", "metrics.json", "trial.json", AGENT_FILE)


def _args(db: str, res: Path, name: str, trials: int, *extra: str, algo: str = "sac"
          ) -> list[str]:
    return ["run", "--algo", algo, "--agent", "conditioned", "--formulation", "aligned",
            "--space", "aligned", "--storage", db, "--study", name, "--results", str(res),
            "--trials", str(trials), "--train-episodes", "1", "--shared-episodes", "3",
            "--test-episodes", str(TEST_EPISODES), "--set", "episode_slots=100",
            "--no-progress", *extra]


def _stored_hashes(db: str, name: str) -> dict[str, str]:
    st = optuna.load_study(study_name=name, storage=open_storage(db))
    return shared_hashes(st)


def _pointers_match(folder: Path, trials: list) -> None:
    """Every complete trial evaluated the final shared agent (its hash), at its own ω1."""
    want = sha256_file(folder / SHARED_DIR / "model.zip")
    for t in trials:
        if t.state.name == "COMPLETE":
            p = json.loads((Path(trial_attrs(t)["artifact_dir"]) / AGENT_FILE).read_text())
            assert p["model_sha256"] == want and p["w1"] == t.params["w1"]
            assert trial_attrs(t)["train_steps"] == 0
            assert trial_attrs(t)["shared_agent_steps"] == 300


# Slow (40 s): two processes sharing one agent are also covered, faster, by
# test_a_waiting_worker_takes_over_from_a_dead_builder; this adds --jobs 2 and the resume.
@pytest.mark.slow
def test_two_workers_exact_n_and_resume_reuses_the_agent(
    tmp_path, study_name, run_cli, load_trials, check_exact
):
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    folder = res / study_name
    rc, out, err = run_cli(*_args(db, res, study_name, 3, "--jobs", "2"))
    assert rc == 0, err
    assert "3/3 complete" in out
    check_exact(load_trials(db, study_name), 3, folder, TEST_EPISODES, files=FILES)
    shared = folder / SHARED_DIR
    assert (shared / COMPLETE_MARKER).is_file()
    assert _stored_hashes(db, study_name)["model.zip"] == sha256_file(shared / "model.zip")
    before = (shared / AGENT_FILE).read_bytes(), (shared / "model.zip").stat().st_mtime_ns
    _pointers_match(folder, load_trials(db, study_name))

    rc, out, err = run_cli(*_args(db, res, study_name, 5, "--jobs", "2"))
    assert rc == 0, err
    trials = load_trials(db, study_name)
    check_exact(trials, 5, folder, TEST_EPISODES, files=FILES)
    # Not retrained: the same agent file, written once (its build time is in agent.json).
    assert ((shared / AGENT_FILE).read_bytes(), (shared / "model.zip").stat().st_mtime_ns) \
        == before
    _pointers_match(folder, trials)
    assert len({t.params["w1"] for t in trials if t.state.name == "COMPLETE"}) == 5

    # Another mode on resume is refused, in one line, and costs nothing stored.
    args = [a for a in _args(db, res, study_name, 6) if a not in ("--shared-episodes", "3")]
    args[args.index("conditioned")] = "per-trial"
    rc, out, err = run_cli(*args)
    assert rc == 2 and "agent (conditioned -> per-trial)" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert len(load_trials(db, study_name)) == len(trials)


# SAC on the log ω1 scale: its trials and a standalone evaluate must see the same column (the
# linear scale, the default, runs in every other conditioned test of the suite).
# ppo-lstm: the recurrent learner, on a 2-pilot history, through the same conditioned path;
# its test phase (one LSTM state per episode) must equal a standalone evaluate's. SBX's is slow
# (test_backend covers its per-trial study and evaluate; this adds the shared agent).
@pytest.mark.parametrize("algo, extra", [("sac", ("--w1-scale", "log")),
                                         ("ppo-lstm", ("--set", "obs_history=2")),
                                         pytest.param("sac", ("--backend", "sbx"),
                                                      marks=pytest.mark.slow)],
                         ids=["sac-log", "ppo-lstm", "sac-sbx"])
def test_trial_equals_a_standalone_evaluate_of_the_agent(tmp_path, study_name, run_cli,
                                                         load_trials, algo, extra):
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    rc, out, err = run_cli(*_args(db, res, study_name, 1, *extra, algo=algo))
    assert rc == 0, err
    scale = "log" if "log" in extra else "linear"
    assert json.loads((res / study_name / SHARED_DIR / AGENT_FILE).read_text())[
        "w1_scale"] == scale
    for t in load_trials(db, study_name):
        m = json.loads((Path(trial_attrs(t)["artifact_dir"]) / "metrics.json").read_text())
        at_w1 = ["--set", f"w1={t.params['w1']!r}"]
        for model, sets in ((trial_attrs(t)["artifact_dir"], []),
                            (str(res / study_name / SHARED_DIR), at_w1)):
            rc, out, err = run_cli("evaluate", "--model", model, "--episodes",
                                   str(TEST_EPISODES), "--steps", "100", "--json", *sets)
            assert rc == 0, err
            ev = json.loads(out)
            for key in ("energy_fraction", "f1", "feasible_episode_fraction",
                        "mean_availability"):
                assert ev[key] == pytest.approx(m[key], rel=1e-12), (model, key)
    rc, out, err = run_cli("evaluate", "--model", str(res / study_name / SHARED_DIR),
                           "--episodes", "2")
    assert rc == 2 and "--set w1=" in err


@pytest.mark.parametrize("extra, message", [
    (["--algo", "ql"], "needs an SB3 learner"),
    (["--space", "tune"], "cannot be sampled"),
    (["--w1", "0.4"], "drop --w1"),
])
def test_refused_combinations(tmp_path, run_cli, extra, message):
    db = f"sqlite:///{tmp_path / 's.db'}"
    args = _args(db, tmp_path / "res", "x", 1)
    for i in range(0, len(extra), 2):
        if extra[i] in args:
            args[args.index(extra[i]) + 1] = extra[i + 1]
        else:
            args += extra[i:i + 2]
    rc, out, err = run_cli(*args)
    assert rc == 2 and message in err and "Traceback" not in err, err


def test_conditioned_options_are_refused_on_a_per_trial_study(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    rc, out, err = run_cli("run", "--algo", "sac", "--shared-episodes", "3", "--storage", db)
    assert rc == 2 and "--shared-episodes" in err
    rc, out, err = run_cli("run", "--algo", "sac", "--w1-scale", "log", "--storage", db)
    assert rc == 2 and "--w1-scale applies to --agent conditioned" in err
    rc, out, err = run_cli(*_args(db, tmp_path / "res", "x", 1), "--w1-scale", "cubic")
    assert rc == 2 and "unknown --w1-scale 'cubic' (choose from linear, log)" in err


@pytest.mark.parametrize("point", ["shared-before-rename",
                                   pytest.param("shared-after-publish", marks=pytest.mark.slow)])
def test_kill_while_the_agent_is_written(tmp_path, study_name, run_cli, start_cli, load_trials,
                                         check_exact, point):
    """Killed with the agent flushed but not in place, or in place before any trial: no trial
    ever loads it half-made, and the next run completes the study (rebuilding the agent, or
    reusing the one in place without retraining it)."""
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    folder = res / study_name
    env = {"KILL_AT": point, "KILL_NTH": "1"}
    p = start_cli(argv=[sys.executable, KILLER, *_args(db, res, study_name, 2)], env=env)
    _, err = p.communicate(timeout=180)
    assert p.returncode == -9, err
    assert not load_trials(db, study_name), "a trial started before the agent was complete"
    kept = None
    if point == "shared-after-publish":
        assert (folder / SHARED_DIR / COMPLETE_MARKER).is_file()
        kept = (folder / SHARED_DIR / AGENT_FILE).read_bytes()
    else:
        assert not (folder / SHARED_DIR).exists()
        (partial,) = folder.glob(f".{SHARED_DIR}.partial-*")
        assert (partial / COMPLETE_MARKER).is_file(), "the kill came before the hashes"

    rc, out, err = run_cli(*_args(db, res, study_name, 2))
    assert rc == 0, err
    trials = load_trials(db, study_name)
    check_exact(trials, 2, folder, TEST_EPISODES, files=FILES)
    assert not list(folder.glob(f".{SHARED_DIR}.partial-*"))
    assert not list(folder.glob(".shared-agent.lock*"))
    _pointers_match(folder, trials)
    assert _stored_hashes(db, study_name)["model.zip"] == \
        sha256_file(folder / SHARED_DIR / "model.zip")
    if kept is not None:  # complete and in place: reused, not retrained
        assert (folder / SHARED_DIR / AGENT_FILE).read_bytes() == kept


def test_a_missing_agent_that_trials_used_is_not_silently_rebuilt(tmp_path, study_name,
                                                                  run_cli):
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    rc, out, err = run_cli(*_args(db, res, study_name, 1))
    assert rc == 0, err
    import shutil

    shutil.rmtree(res / study_name / SHARED_DIR)
    rc, out, err = run_cli(*_args(db, res, study_name, 1))  # complete: nothing to do
    assert rc == 0, err
    rc, out, err = run_cli(*_args(db, res, study_name, 2))
    assert rc == 2 and "would mix two" in err and len(err.strip().splitlines()) == 1, err


def test_a_waiting_worker_takes_over_from_a_dead_builder(tmp_path, study_name, start_cli,
                                                         load_trials, check_exact, stall):
    """A builds the agent and stalls mid-training; B waits on the lock; A is killed; B sees
    the lock's process is gone, trains the agent itself and completes the study."""
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    folder = res / study_name
    hook_env, wait = stall()
    a = start_cli(*_args(db, res, study_name, 2), env=hook_env)
    wait(1, a)
    b = start_cli(*_args(db, res, study_name, 2))
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in b.stderr], daemon=True)
    reader.start()
    line = ""
    while "waiting for the shared agent" not in line:
        line = lines.get(timeout=120)  # B prints it once it finds the lock held
    assert f":{a.pid}" in line
    a.kill()
    a.communicate(timeout=30)
    assert b.wait(timeout=300) == 0
    reader.join(timeout=30)
    err = "".join(lines.queue)
    assert "Traceback" not in err, err
    trials = load_trials(db, study_name)
    check_exact(trials, 2, folder, TEST_EPISODES, files=FILES)
    _pointers_match(folder, trials)
    built_by = json.loads((folder / SHARED_DIR / AGENT_FILE).read_text())["built_by"]
    assert built_by.endswith(f":{b.pid}")
    assert os.path.exists(folder / SHARED_DIR / COMPLETE_MARKER)
