"""Evidence plans as data files: the built-in ones, a user's own, and bad files."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from linkadapt.study.core import LinkadaptError
from linkadapt.study.evidence._plan import seed_plans, studies_of
from linkadapt.study.evidence._planfile import builtin_plans, expand, load_plan, parse_plan

ROOT = Path(__file__).resolve().parents[2]

#: One new learner that no code names: QL per trial at a budget of seconds.
USER_PLAN = """
description = "my tiny plan"
[defaults]
preset = "quick"
trials = 1
train_episodes = 2
test_episodes = 20
formulation = "aligned"
[learners.my-ql]
algo = "ql"
agent = "per-trial"
description = "QL with 5 grid points"
scenario = { ql_bins = 5 }
[[phases]]
learners = ["my-ql"]
scenarios = ["block", "half-busy"]
seeds = 2
"""


def test_every_builtin_plan_is_a_file_in_plans() -> None:
    on_disk = sorted(p.stem for p in (ROOT / "plans").glob("*.toml"))
    assert list(builtin_plans()) == on_disk
    assert {"formulation", "scenarios", "backends", "history", "slots", "budget",
            "ranking"} <= set(on_disk)
    for name in on_disk:  # by name and by path: the same studies
        by_name = studies_of(name, "sqlite:///x.db", "r")
        by_path = expand(load_plan(str(ROOT / "plans" / f"{name}.toml")), "sqlite:///x.db", "r")
        assert by_name == by_path and by_name
        for p in by_name:
            p.config.validate()


def test_expansion_order_is_seeds_then_scenarios_then_learners() -> None:
    names = [p.config.study for p in expand(parse_plan(USER_PLAN), "sqlite:///x.db", "r")]
    assert names == ["my-ql-trial-block-s0", "my-ql-trial-half-busy-s0",
                     "my-ql-trial-block-s1", "my-ql-trial-half-busy-s1"]
    cfg = expand(parse_plan(USER_PLAN), "sqlite:///x.db", "r")[3].config
    assert (cfg.algo, cfg.agent_seed, cfg.scenario.ql_bins, cfg.train_episodes) == ("ql", 1, 5, 2)
    assert cfg.scenario.activation < 1.0  # half-busy's physics under the plan's formulation


def test_the_ranking_plan_shares_the_studies_other_plans_trained() -> None:
    ranking = {p.config.study: p for p in studies_of("ranking", "sqlite:///x.db", "r")}
    others = {p.config.study: p for p in seed_plans("sqlite:///x.db", "r")}
    for name in ("sac-sbx-100k-cond-block-s0", "ddpg-sbx-cond-ar1-100-s4", "ppo-cond-block-s2",
                 "ql-trial-ar1-100-s1", "ppo-lstm-cond-block-s3"):
        assert ranking[name].config == others[name].config
    learners = {p.learner for p in ranking.values()}
    assert learners == {"sac-sbx-100k", "ddpg-sbx", "td3-sbx", "a2c", "ppo", "ql", "ppo-lstm"}
    assert {p.config.agent_seed for p in ranking.values()} == set(range(5))


def test_a_users_plan_file_runs_with_no_code_change(run_cli, tmp_path: Path) -> None:
    plan = tmp_path / "mine.toml"
    plan.write_text(USER_PLAN)
    store = ["--plan", str(plan), "--storage", f"sqlite:///{tmp_path / 'e.db'}",
             "--results", str(tmp_path / "r")]
    rc, out, err = run_cli("evidence", *store, "--list")
    assert rc == 0, err
    assert "0 of 4 studies done" in out and not (tmp_path / "e.db").exists()  # --list reads
    rc, out, err = run_cli("evidence", *store, "--only", "*/half-busy")
    assert rc == 0, err
    rc, out, _ = run_cli("evidence", *store, "--list")
    assert "my-ql-trial-half-busy-s1" in out and "2 of 4 studies done" in out
    with sqlite3.connect(tmp_path / "e.db") as db:
        names = {n for (n,) in db.execute("select study_name from studies")}
    assert names == {"my-ql-trial-half-busy-s0", "my-ql-trial-half-busy-s1"}


@pytest.mark.parametrize("text, says", [
    ("[defaults]\npresett = 'quick'\n[learners.a]\n[[phases]]\nlearners=['a']",
     "unknown key 'presett' (did you mean 'preset'?)"),
    ("[learners.sac]\n[[phases]]\nlearners = ['sacc']", "learner 'sacc' has no"),
    ("[learners.sac]\n[[phases]]\nlearners = ['sac']\nscenarios = ['rayleigh']",
     "unknown scenario 'rayleigh'"),
    ("[learners.sac]\n[[phases]]\nlearners = ['sac']\nseeds = 0", "seeds must be"),
    ("[learners.sac]\nscenario = { obs_histroy = 3 }\n[[phases]]\nlearners = ['sac']",
     "obs_histroy"),
    ("[learners.sac]\n", "no [[phases]]"),
    ("[learners.sac\n", "not valid TOML"),
])
def test_a_bad_plan_file_is_one_line_naming_the_fault(text: str, says: str) -> None:
    with pytest.raises(LinkadaptError) as e:
        expand(parse_plan(text, "mine"), "sqlite:///x.db", "r")
    assert says in str(e.value) and "\n" not in str(e.value)


def test_bad_plan_names_through_the_cli_write_nothing(run_cli, tmp_path: Path) -> None:
    for plan, says in (("histroy", "did you mean history?"),
                       ("missing.toml", "cannot read plan file 'missing.toml'")):
        rc, _, err = run_cli("evidence", "--plan", plan, "--storage",
                             f"sqlite:///{tmp_path / 'e.db'}", "--results", str(tmp_path / "r"))
        assert rc == 2 and says in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "e.db").exists() and not (tmp_path / "r").exists()
