"""`linkadapt run`, `status`, `report` and `scenario` end to end through subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import cli_process

ROOT = Path(__file__).resolve().parents[2]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return cli_process(cwd, *args)


def test_run_status_report_on_default_storage(tmp_path: Path) -> None:
    common = ["--test-episodes", "20", "--set", "episode_slots=50"]
    r = _cli(["run", "--algo", "fbl-la", "--trials", "3", *common], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3/3 complete" in r.stdout
    assert (tmp_path / "results" / "studies.db").is_file()  # the embedded default
    assert "trial" in r.stderr and "%" in r.stderr  # the progress bar
    r = _cli(["run", "--algo", "ql", "--trials", "1", "--train-episodes", "1", *common], tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli(["status", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {row["study"]: row for row in json.loads(r.stdout)}
    assert set(rows) == {"fbl-la-quick", "ql-quick"}
    for key in ("study", "algo", "complete", "running", "failed", "feasible"):
        assert key in rows["fbl-la-quick"]
    assert rows["fbl-la-quick"]["complete"] == 3 and rows["ql-quick"]["algo"] == "ql"
    r = _cli(["status"], tmp_path)
    assert r.returncode == 0 and "fbl-la-quick" in r.stdout
    r = _cli(["report", "--out", "rep"], tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("trials.csv", "fronts.csv", "summary.csv", "pareto.png", "REPORT.md"):
        assert (tmp_path / "rep" / name).is_file(), name
    report = (tmp_path / "rep" / "REPORT.md").read_text()
    assert "**Demo-grade:**" in report and "fbl-la-quick" in report.split("Demo-grade")[1]


def test_report_on_empty_storage_fails_cleanly(tmp_path: Path) -> None:
    r = _cli(["run", "--algo", "nope"], tmp_path)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1
    r = _cli(["report", "--storage", f"sqlite:///{tmp_path}/empty.db"], tmp_path)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_the_settings_table_is_generated_from_config_and_complete() -> None:
    import dataclasses

    from linkadapt.envs import ScenarioConfig
    from linkadapt.study.cli._tools import scenario_markdown

    table = scenario_markdown()
    assert table in (ROOT / "docs" / "cli.md").read_text()
    # sparse fields too (obs_history, obs_change_flag, obs_level ...): every field has its row
    rows = [r.split("|")[1].strip(" `") for r in table.splitlines()[2:]]
    assert rows == [f.name for f in dataclasses.fields(ScenarioConfig)]


def test_ci_runs_the_readme_test_command() -> None:
    assert "make test" in (ROOT / ".ci" / "run").read_text()
    assert "make test" in (ROOT / "README.md").read_text()


def test_importing_the_packages_changes_no_global_state() -> None:
    """Warning filters and Optuna's verbosity are the CLI's business (cli.main), not import's."""
    code = """
import warnings, optuna, scipy.special, scipy.stats, gymnasium, matplotlib, torch, tqdm
import pandas, stable_baselines3, matplotlib.figure, matplotlib.backends.backend_agg
import stable_baselines3.common.base_class
import os
before, level = list(warnings.filters), optuna.logging.get_verbosity()
env = dict(os.environ)
import linkadapt, linkadapt.envs, linkadapt.analysis, linkadapt.study.run, linkadapt.study.storage
import linkadapt.study.agents._sb3, linkadapt.study.cli
assert warnings.filters == before, [f for f in warnings.filters if f not in before]
assert optuna.logging.get_verbosity() == level
assert dict(os.environ) == env, set(os.environ.items()) ^ set(env.items())
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, env=_no_thread_vars())
    assert r.returncode == 0, r.stderr


def _no_thread_vars() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


def test_the_command_runs_one_blas_thread_unless_the_user_set_more() -> None:
    """``linkadapt`` loads numpy (and its BLAS pool, one thread per core) as it imports the
    package, before it can set the thread variables: its own pool is cut at run time, to what
    its worker processes get from the variables. A user's own choice is kept."""
    code = """
import json, os
from threadpoolctl import threadpool_info
from linkadapt.study.cli import main
first = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
assert main(["scenario"]) == 0
after = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
print(json.dumps([first, after, os.environ["OPENBLAS_NUM_THREADS"]]))
"""
    def run(**extra: str) -> list:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=120, env={**_no_thread_vars(), **extra})
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    first, after, var = run()
    assert first and after == [1] * len(first) and var == "1"
    if (os.cpu_count() or 1) > 1:  # the pool the import made: one thread per core
        assert max(first) > 1
        assert run(OPENBLAS_NUM_THREADS="2")[1] == [2] * len(first)


def test_progress_bar_counts_training_steps(tmp_path: Path) -> None:
    r = _cli(["run", "--algo", "ql", "--trials", "1", "--train-episodes", "40",
              "--test-episodes", "5"], tmp_path)
    assert r.returncode == 0, r.stderr
    # stderr is a pipe here: plain lines, not a bar's carriage returns
    assert "20,000/20,000 steps (100%)" in r.stderr and "trials=1/1" in r.stderr, r.stderr
    assert "\r" not in r.stderr
    assert not list((tmp_path / "results" / "ql-quick" / ".progress").glob("*.json"))


def test_tensorboard_without_the_package_is_one_clear_line(tmp_path: Path) -> None:
    import importlib.util

    if importlib.util.find_spec("tensorboard") is not None:
        import pytest

        pytest.skip("tensorboard is installed here")
    r = _cli(["run", "--algo", "sac", "--tensorboard", "tb", "--trials", "1"], tmp_path)
    assert r.returncode == 2 and "pip install tensorboard" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "results").exists()  # refused before anything was created


def test_every_option_of_every_command_has_help_text():
    import argparse

    from linkadapt.study.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {'/'.join(act.option_strings)}"
               for name, sp in subs.choices.items() for act in sp._actions
               if act.option_strings and act.dest != "help" and not act.help]
    assert not missing, missing


def test_compare_two_studies_and_refuse_different_test_slots(tmp_path, run_cli):
    db = f"sqlite:///{tmp_path / 's.db'}"
    common = ["--storage", db, "--trials", "3", "--test-episodes", "30", "--set",
              "episode_slots=100", "--no-progress", "--results", str(tmp_path / "r")]
    for algo, seed in (("fbl-la", "0"), ("olla", "0"), ("const", "1")):
        rc, out, err = run_cli("run", "--algo", algo, "--seed", seed, *common)
        assert rc == 0, err
    rc, out, err = run_cli("compare", "--storage", db, "--study", "fbl-la-quick", "--study",
                           "olla-quick", "--out", str(tmp_path / "c.md"))
    assert rc == 0, err
    assert "| fbl-la-quick | 3 |" in out and "HV in box" in out
    assert (tmp_path / "c.md").read_text().startswith("<!-- written by `linkadapt compare")
    rc, out, err = run_cli("compare", "--storage", db, "--study", "fbl-la-quick", "--study",
                           "const-quick")
    assert rc == 2 and "not on the same test slots" in err and len(err.splitlines()) == 1
    rc, out, err = run_cli("compare", "--storage", db, "--study", "fbl-la-quick", "--study",
                           "nope")
    assert rc == 2 and "no study 'nope'" in err


def test_scenario_suite_on_the_command_line(tmp_path: Path) -> None:
    """`linkadapt scenario` lists the suite; --scenario picks one on run and evaluate, names the
    study after it and stores it; a model is moved to another channel with its trial kept."""
    r = _cli(["scenario"], tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("block", "ar1-100", "ar1-500", "block-5", "half-busy", "strong-inr"):
        assert f"  {name} " in r.stdout
    r = _cli(["scenario", "--scenario", "ar1-500", "--formulation", "aligned", "--json"],
             tmp_path)
    cfg = json.loads(r.stdout)
    assert (cfg["fading"], cfg["doppler_hz"], cfg["obs_signal"]) == ("ar1", 500.0, "gain")
    r = _cli(["scenario", "--scenario", "ar1-50"], tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "unknown scenario 'ar1-50'" in r.stderr and "did you mean" in r.stderr

    db = f"sqlite:///{tmp_path / 's.db'}"
    r = _cli(["run", "--algo", "fbl-la", "--scenario", "block-5", "--trials", "1",
              "--test-episodes", "5", "--storage", db, "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    import optuna

    from linkadapt.study.storage import study_meta

    (summary,) = optuna.get_all_study_summaries(db)
    assert summary.study_name == "fbl-la-quick-block-5"
    meta = study_meta(optuna.load_study(study_name=summary.study_name, storage=db))
    assert meta["scenario_name"] == "block-5" and meta["scenario"]["coherence_slots"] == 5
    trial = tmp_path / "results" / "fbl-la-quick-block-5" / "trial-0"
    r = _cli(["evaluate", "--model", str(trial), "--scenario", "ar1-100", "--episodes", "5",
              "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["scenario"] == "ar1-100"
    r = _cli(["evaluate", "--model", str(trial), "--episodes", "5", "--json"], tmp_path)
    assert json.loads(r.stdout)["scenario"] == "block-5"  # its own channel by default
