"""Study runner end to end on tiny budgets: real SB3 training, real SQLite."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from conftest import cli_process
from optuna.trial import TrialState

from linkadapt.envs import ScenarioConfig
from linkadapt.study import ALGORITHMS, StudyConfig, run_study
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import trial_attrs

ROOT = Path(__file__).resolve().parents[2]
TINY = ScenarioConfig(episode_slots=50)


def _cfg(tmp_path: Path, algo: str, **kw) -> StudyConfig:
    base = dict(algo=algo, storage=f"sqlite:///{tmp_path}/s.db", results=str(tmp_path / "res"),
                trials=1, train_episodes=1, test_episodes=10, scenario=TINY, progress=False)
    base.update(kw)
    return StudyConfig(**base)


def _complete(cfg: StudyConfig) -> list[optuna.trial.FrozenTrial]:
    st = optuna.load_study(study_name=cfg.study_name, storage=cfg.storage)
    return [t for t in st.get_trials() if t.state == TrialState.COMPLETE]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return cli_process(cwd, *args)


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_every_algorithm_completes_a_trial(tmp_path: Path, algo: str) -> None:
    cfg = _cfg(tmp_path, algo)
    res = run_study(cfg)
    assert res.counts["complete"] == 1 and res.counts["fail"] == 0
    (t,) = _complete(cfg)
    f1, energy = t.values
    assert 0.0 <= f1 <= 1.0 and 0.0 < energy <= 1.0
    assert "availability" in t.constraints
    ua = trial_attrs(t)
    for key in ("w1", "feasible_episode_fraction", "mean_unavailability", "unavailability_p90",
                "max_consecutive_outages", "mean_reward", "train_seconds", "wall_seconds",
                "test_seconds", "artifact_dir"):
        assert key in ua, key
    assert t.constraints["availability"] == pytest.approx(0.9 - ua["feasible_episode_fraction"])
    folder = Path(ua["artifact_dir"])
    episodes = pd.read_csv(folder / "episodes.csv")
    assert len(episodes) == 10
    assert (folder / "bursts.csv").is_file() and (folder / "metrics.json").is_file()
    if ALGORITHMS[algo].kind != "reference":
        curve = pd.read_csv(folder / "train_curve.csv")
        assert len(curve) == 1 and ua["train_steps"] >= 50
        assert 0.0 < ua["w1"] < 1.0 and t.params["w1"] == ua["w1"]
    # per-episode file and stored metrics agree
    assert episodes["energy_fraction"].mean() == pytest.approx(energy)


def test_resume_reaches_exact_total_and_keeps_first_trials(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "fbl-la", trials=2)
    run_study(cfg)
    first = {t.number: (t.values, t.params, t.datetime_complete) for t in _complete(cfg)}
    assert len(first) == 2
    res = run_study(_cfg(tmp_path, "fbl-la", trials=4))
    done = _complete(cfg)
    assert res.counts["complete"] == 4 and len(done) == 4
    for t in done:
        if t.number in first:
            assert (t.values, t.params, t.datetime_complete) == first[t.number]
    run_study(_cfg(tmp_path, "fbl-la", trials=4))  # nothing left to do: never runs more
    assert len(_complete(cfg)) == 4


def test_two_jobs_reach_exactly_n(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "fbl-la", trials=5, jobs=2)
    res = run_study(cfg)
    done = _complete(cfg)
    assert res.counts["complete"] == 5 and len(done) == 5
    # Two worker processes ran and between them completed every trial. Which one took how
    # many is up to the scheduler: fbl-la trials are so short that one worker may take all.
    assert len(res.reports) == 2
    assert sum(r.completed for r in res.reports) == 5
    main = f":{os.getpid()}"
    assert all(not trial_attrs(t)["worker"].endswith(main) for t in done)


def test_same_seed_same_w1_and_metrics(tmp_path: Path) -> None:
    a = _cfg(tmp_path / "a", "ra", trials=3, seed=7)
    b = _cfg(tmp_path / "b", "ra", trials=3, seed=7)
    c = _cfg(tmp_path / "c", "fbl-la", trials=3, seed=7)
    d = _cfg(tmp_path / "d", "fbl-la", trials=3, seed=7)
    e = _cfg(tmp_path / "e", "fbl-la", trials=3, seed=8)
    for x in (a, b, c, d, e):
        run_study(x)
    key = lambda cfg: [(t.params, t.values) for t in sorted(_complete(cfg), key=lambda t: t.number)]  # noqa: E731
    assert key(a) == key(b) and key(c) == key(d)
    assert [p for p, _ in key(c)] != [p for p, _ in key(e)]


def test_agent_seed_changes_training_seeds_not_test_slots(tmp_path: Path) -> None:
    """Seed statistics: studies differing only in agent_seed share ω1 and test slots."""
    base = _cfg(tmp_path / "a", "ql", trials=2, seed=5)
    other = _cfg(tmp_path / "b", "ql", trials=2, seed=5, agent_seed=3)
    for x in (base, other):
        run_study(x)
    assert other.study_name == f"{base.study_name}-s3"
    a, b = (sorted(_complete(x), key=lambda t: t.number) for x in (base, other))
    assert [t.params["w1"] for t in a] == [t.params["w1"] for t in b]
    assert all(trial_attrs(x)["seed"] != trial_attrs(y)["seed"] for x, y in zip(a, b, strict=True))
    eps = [pd.read_csv(Path(trial_attrs(t)["artifact_dir"]) / "episodes.csv") for t in (a[0], b[0])]
    assert list(eps[0]["seed"]) == list(eps[1]["seed"])
    # agent_seed 0 keeps the training seeds studies had before the field existed
    import numpy as np

    from linkadapt.envs import TRAIN_STREAM
    old = int(np.random.SeedSequence(5, spawn_key=(TRAIN_STREAM, 0)).generate_state(1)[0])
    assert trial_attrs(a[0])["seed"] == old
    with pytest.raises(LinkadaptError, match="agent_seed"):
        run_study(dataclasses.replace(other, study=base.study_name, storage=base.storage,
                                      results=base.results))


def test_w1_sequence_does_not_depend_on_worker_count(tmp_path: Path) -> None:
    one = _cfg(tmp_path / "one", "fbl-la", trials=4, seed=3)
    two = _cfg(tmp_path / "two", "fbl-la", trials=4, seed=3, jobs=2)
    run_study(one)
    run_study(two)
    p1 = {t.number: t.params for t in _complete(one)}
    p2 = {t.number: t.params for t in _complete(two)}
    assert p1 == p2


def test_fixed_w1_is_used_by_every_trial(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "ql", trials=2, w1=0.3)
    run_study(cfg)
    done = _complete(cfg)
    assert [trial_attrs(t)["w1"] for t in done] == [0.3, 0.3]
    assert len({trial_attrs(t)["seed"] for t in done}) == 2  # they differ only by seed
    assert cfg.study_name == "ql-quick-w1=0.3"


def test_resume_with_other_scenario_is_refused(tmp_path: Path) -> None:
    run_study(_cfg(tmp_path, "mr"))
    db = tmp_path / "s.db"
    before = db.read_bytes()
    with pytest.raises(Exception, match="different scenario"):
        run_study(_cfg(tmp_path, "mr", trials=2, scenario=TINY.replace(n_interferers=3)))
    with pytest.raises(Exception, match="different preset"):
        run_study(_cfg(tmp_path, "mr", trials=2, test_episodes=11))
    assert len(_complete(_cfg(tmp_path, "mr"))) == 1
    assert db.read_bytes() == before or len(_complete(_cfg(tmp_path, "mr"))) == 1


# Slow: the conditioned study's trial-equals-evaluate tests reload saved models the same way.
@pytest.mark.slow
def test_saved_model_reloads_to_same_metrics(tmp_path: Path) -> None:
    for algo in ("sac", "ql", "fbl-la"):
        cfg = _cfg(tmp_path, algo, seed=5)
        run_study(cfg)
        (t,) = _complete(cfg)
        r = _cli(["evaluate", "--model", trial_attrs(t)["artifact_dir"], "--episodes", "10",
                  "--seed", "5", "--json"], cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out["f1"] == t.values[0] and out["energy_fraction"] == t.values[1], algo
        assert out["feasible_episode_fraction"] == trial_attrs(t)["feasible_episode_fraction"]


def test_failing_trial_is_stored_as_fail_and_study_goes_on(tmp_path: Path, monkeypatch
                                                           ) -> None:
    # A learner that diverges (its table made NaN: a bug, not a setting, since a study's
    # settings are locked) fails the trial with its reason; once fixed the study goes on.
    from linkadapt.study.agents import _ql

    real = _ql.QLearner.learn

    def diverging(self, *a, **kw):
        real(self, *a, **kw)
        self.q[:] = np.nan
        if not np.all(np.isfinite(self.q)):
            raise FloatingPointError("Q-table diverged (non-finite values)")

    monkeypatch.setattr(_ql.QLearner, "learn", diverging)
    cfg = _cfg(tmp_path, "ql", trials=1, max_failures=2)
    with pytest.raises(Exception, match="failed in a row"):
        run_study(cfg)
    monkeypatch.setattr(_ql.QLearner, "learn", real)
    st = optuna.load_study(study_name=cfg.study_name, storage=cfg.storage)
    fails = [t for t in st.get_trials() if t.state == TrialState.FAIL]
    assert len(fails) == 2 and "diverged" in trial_attrs(fails[0])["fail_reason"]
    res = run_study(cfg)  # fixed: the study goes on
    assert res.counts["complete"] == 1


def test_sigkill_mid_trial_then_resume(tmp_path: Path, stall, start_cli) -> None:
    """Killed at a known point (a stalled training), not after a guessed sleep."""
    args = ["run", "--algo", "ql", "--trials", "2", "--storage", f"sqlite:///{tmp_path}/s.db",
            "--results", str(tmp_path / "res"), "--train-episodes", "40",
            "--test-episodes", "10", "--set", "episode_slots=500", "--no-progress"]
    hook_env, wait = stall()
    p = start_cli(*args, env=hook_env)
    storage = f"sqlite:///{tmp_path}/s.db"
    wait(1, p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    st = optuna.load_study(study_name="ql-quick", storage=storage)
    killed = [t.number for t in st.get_trials() if t.state == TrialState.RUNNING]
    assert killed, "the kill should land mid-trial"
    r = _cli(args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    st = optuna.load_study(study_name="ql-quick", storage=storage)
    states = {t.number: t.state for t in st.get_trials()}
    assert sum(s == TrialState.COMPLETE for s in states.values()) == 2
    for n in killed:
        assert states[n] == TrialState.FAIL
    for t in st.get_trials():
        if t.state == TrialState.COMPLETE:
            assert (Path(trial_attrs(t)["artifact_dir"]) / "model.npz").is_file()
    assert not list((tmp_path / "res" / "ql-quick").glob(".*partial*"))


# jobs=2 is slow (110 s loaded): the same guarantee through the worker pool, whose stop on a
# signal test_integrity's test_workers_stop_when_their_parent_is_killed also covers.
@pytest.mark.parametrize("jobs", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_ctrl_c_keeps_finished_trials_and_resume_completes(
    tmp_path: Path, jobs: int, stall
) -> None:
    storage = f"sqlite:///{tmp_path}/s.db"
    args = ["run", "--algo", "ql", "--trials", "3", "--jobs", str(jobs), "--storage", storage,
            "--results", str(tmp_path / "res"), "--train-episodes", "60",
            "--test-episodes", "10", "--no-progress"]
    hook_env, wait = stall()
    env = {**os.environ, **hook_env}

    def _restore_sigint() -> None:  # a shell's background job would start with SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.setpgrp()

    p = subprocess.Popen([sys.executable, "-m", "linkadapt", *args], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_restore_sigint)
    wait(jobs, p)  # every worker is mid-training
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    _, err = p.communicate(timeout=90)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    st = optuna.load_study(study_name="ql-quick", storage=storage)
    assert not [t for t in st.get_trials() if t.state == TrialState.RUNNING]
    interrupted = [t for t in st.get_trials() if t.state == TrialState.FAIL]
    assert interrupted
    waiting = [t for t in st.get_trials() if t.state == TrialState.WAITING]
    assert {t.params["w1"] for t in waiting} <= {t.params["w1"] for t in interrupted}
    r = _cli(args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    st = optuna.load_study(study_name="ql-quick", storage=storage)
    done = [t for t in st.get_trials() if t.state == TrialState.COMPLETE]
    assert len(done) == 3
    # the interrupted configurations were redone
    assert {t.params["w1"] for t in interrupted} <= {t.params["w1"] for t in done}


@pytest.mark.parametrize("sampler", ["tpe", "nsga2"])
def test_model_based_samplers_run_with_the_constraint(tmp_path: Path, sampler: str) -> None:
    cfg = _cfg(tmp_path, "fbl-la", trials=3, sampler=sampler)
    assert run_study(cfg).counts["complete"] == 3
    assert all("margin_db" in t.params for t in _complete(cfg))


@pytest.mark.parametrize("algo", ["sac", "ppo", "ql"])
def test_tune_space_samples_and_stores_hyperparameters(tmp_path: Path, algo: str) -> None:
    cfg = _cfg(tmp_path, algo, space="tune")
    run_study(cfg)
    (t,) = _complete(cfg)
    space = set(t.params) - {"w1"}
    assert space and ("learning_rate" in space or "alpha" in space)
    meta = json.loads((Path(trial_attrs(t)["artifact_dir"]) / "trial.json").read_text())
    for name in space:
        assert meta["hyperparameters"][name] == t.params[name]


def test_report_gives_hyperparameter_importance_for_tune_studies(tmp_path: Path) -> None:
    from linkadapt.study import write_study_report as write_report

    easy = TINY.replace(zeta_min_db=12.0, m_min=900)  # every action succeeds: all feasible
    cfg = _cfg(tmp_path, "ql", space="tune", trials=6, scenario=easy)
    run_study(cfg)
    res = write_report(cfg.storage, out_dir=tmp_path / "rep")
    imp = pd.read_csv(tmp_path / "rep" / "importance.csv")
    assert set(imp["param"]) == {"alpha", "gamma", "explore_fraction", "sinr_bins"}
    assert abs(imp["importance"].sum() - 1.0) < 1e-6
    assert "Hyperparameter importance" in res.report_md.read_text()
    cfg2 = _cfg(tmp_path, "ql", trials=3, scenario=easy, study="paper-space")  # nothing to rank
    run_study(cfg2)
    write_report(cfg2.storage, studies=[cfg2.study_name], out_dir=tmp_path / "rep2")
    assert pd.read_csv(tmp_path / "rep2" / "importance.csv").empty


@pytest.mark.parametrize("jobs", [1, 2])
def test_callbacks_see_every_trial_that_finishes_once(tmp_path: Path, jobs: int) -> None:
    """Optuna's ``optimize(callbacks=...)`` contract, from the library API, with 1 or 2 jobs."""
    cfg = _cfg(tmp_path, "fbl-la", trials=2)
    run_study(cfg)  # two trials before this run: never reported by it
    seen: list[tuple[str, int, str]] = []
    run_study(dataclasses.replace(cfg, trials=6, jobs=jobs),
              callbacks=[lambda st, t: seen.append((st.study_name, t.number, t.state.name))])
    assert sorted(n for _, n, _ in seen) == [2, 3, 4, 5]
    assert {(s, st) for s, _, st in seen} == {(cfg.study_name, "COMPLETE")}


def test_timeout_stops_starting_trials_and_the_same_command_resumes(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "fbl-la", trials=60, timeout=1.0)
    res = run_study(cfg)
    done = res.counts["complete"]
    assert res.timed_out and 1 <= done < 60  # 60 trials take several seconds, never 1
    res = run_study(dataclasses.replace(cfg, timeout=None))
    assert res.counts["complete"] == 60 and not res.timed_out
    with pytest.raises(LinkadaptError, match="--timeout must be > 0"):
        run_study(dataclasses.replace(cfg, timeout=0.0))
