"""``linkadapt judge`` end to end: the four rules against brute force on a real (tiny) QL
study, the genie beside it, the out-of-sample run equal to ``evaluate``, one-line refusals."""

import json
from pathlib import Path

import optuna
import pytest

from linkadapt.envs import (
    TEST_STREAM,
    ScenarioConfig,
    episode_seeds,
    feasibility_edge,
    make_reference,
    simulate,
)
from linkadapt.study.storage import study_meta, trial_attrs
from linkadapt.study.storage._schema import is_feasible

EPISODES = 30


@pytest.fixture(scope="module")
def studies(tmp_path_factory, cli_in):
    root = tmp_path_factory.mktemp("judge")
    db = f"sqlite:///{root / 's.db'}"
    common = ["--storage", db, "--test-episodes", str(EPISODES), "--set", "episode_slots=100",
              "--no-progress", "--results", str(root / "r")]
    for args in (["--algo", "ql", "--trials", "3", "--train-episodes", "40"],
                 ["--algo", "fbl-la", "--trials", "2"]):
        rc, _, err = cli_in(root, "run", *args, *common)
        assert rc == 0, err
    return root, db


def test_judge_matches_brute_force(studies, cli_in) -> None:
    root, db = studies
    rc, out, err = cli_in(root, "judge", "--storage", db, "--json")
    assert rc == 0, err
    (j,) = json.loads(out)  # the reference study is one of the bars, not judged
    assert j["study"] == "ql-quick" and j["algo"] == "ql"

    st = optuna.load_study(study_name="ql-quick", storage=db)
    meta = study_meta(st)
    cfg = ScenarioConfig.from_dict(meta["scenario"])
    seeds = episode_seeds(meta["seed"], EPISODES, TEST_STREAM)
    done = st.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    feas = [t for t in done if is_feasible(t.constraints)]
    # the documented rule: least energy of the feasible; else the most feasible episodes,
    # then the least energy, then the smaller number
    best = min(feas, key=lambda t: (t.values[1], t.values[0], t.number)) if feas else max(
        done, key=lambda t: (trial_attrs(t)["feasible_episode_fraction"], -t.values[1],
                             -t.number))
    assert (j["trials"], j["feasible"]) == (3, len(feas))
    assert j["best"]["number"] == best.number
    assert j["best"]["energy_fraction"] == best.values[1]

    genie = simulate(make_reference("genie", cfg), cfg, seeds=seeds).summary
    edges = {n: feasibility_edge(n, cfg, seeds) for n in ("fbl-la", "causal", "const")}
    assert j["references"]["genie"]["energy_fraction"] == genie["energy_fraction"]
    for n, e in edges.items():
        assert j["references"][n]["param"] == {e.param: e.value}
        assert j["references"][n]["energy_fraction"] == e.result.summary["energy_fraction"]
    e, a = best.values[1], trial_attrs(best)
    expected = [msg for bad, msg in (
        (not is_feasible(best.constraints), "infeasible"),
        (not e < edges["const"].result.summary["energy_fraction"], "does not beat const"),
        (not e < edges["fbl-la"].result.summary["energy_fraction"], "does not beat fbl-la"),
        (a["constant_policy"] or a["obs_dependence_db"] < 1.0, "action ignores the observation"),
        (a["outage_farming"], "farms outages")) if bad]
    assert j["verdict"] == expected and j["counts"] is (expected == [])
    # causal is information beside the rules: the energy ratio to its edge, and no rule
    assert j["versus_causal"] == e / edges["causal"].result.summary["energy_fraction"]
    assert j["scenario"] == "block"
    assert j["holdout_counts"] is (j["counts"] and j["holdout_verdict"] == [])

    # out of sample: the judged trial equals `evaluate --model` on seed 777's test slots
    rc, out, err = cli_in(root, "evaluate", "--model", a["artifact_dir"], "--seed", "777",
                          "--episodes", str(EPISODES), "--json")
    assert rc == 0, err
    ev = json.loads(out.strip().splitlines()[-1])
    assert j["holdout_seed"] == 777
    assert j["holdout"]["best trial"]["energy_fraction"] == ev["energy_fraction"]
    assert j["holdout"]["best trial"]["f1"] == ev["f1"]
    hold = episode_seeds(777, EPISODES, TEST_STREAM)
    fbl = make_reference("fbl-la", cfg, **{edges["fbl-la"].param: edges["fbl-la"].value})
    assert j["holdout"]["fbl-la"]["energy_fraction"] == simulate(
        fbl, cfg, seeds=hold).summary["energy_fraction"]


def test_judge_text_shows_the_bars_the_limit_and_the_verdict(studies, cli_in) -> None:
    root, db = studies
    rc, out, err = cli_in(root, "judge", "--storage", db, "--study", "ql-quick", "--no-holdout",
                          "--out", str(root / "j.md"))
    assert rc == 0, err
    written = (root / "j.md").read_text()
    assert written.startswith(f"<!-- written by `linkadapt judge --storage {db} --study ql-quick "
                              "--no-holdout --out ")
    assert written.endswith(out)  # the same Markdown as printed
    assert out.startswith("Edges and the judged trial are chosen here on each study's own test")
    assert "\n## ql-quick (ql on block): 3 complete" in out
    for row in ("| genie |", "| fbl-la | margin_db=", "| const | power_db="):
        assert row in out
    assert "**Verdict: " in out and "Out of sample" not in out
    assert "[1/1, " in err and "reference edges on 30 × 100 test slots" in err  # progress


@pytest.mark.parametrize(("args", "msg"), [
    (["--study", "fbl-la-quick"], "only learned policies are judged"),
    (["--study", "nope"], "no study 'nope'"),
    (["--holdout-seed", "0"], "is the study seed of ql-quick"),
    (["--out", "no/such/folder/j.md"], "its folder does not exist"),
    (["--out", "j.md", "--json"], "cannot be combined with --json"),
])
def test_judge_refuses_in_one_line(studies, cli_in, args, msg) -> None:
    root, db = studies
    rc, out, err = cli_in(root, "judge", "--storage", db, *args)
    assert rc == 2 and out == "" and msg in err and len(err.strip().splitlines()) == 1, err


def test_a_changed_model_stops_the_out_of_sample_run_in_one_line(studies, cli_in) -> None:
    root, db = studies
    st = optuna.load_study(study_name="ql-quick", storage=db)
    folders = {trial_attrs(t)["artifact_dir"] for t in st.get_trials()}
    models = [p for f in folders for p in Path(f).glob("model.*")]
    saved = {p: p.read_bytes() for p in models}
    try:
        for p in models:
            p.write_bytes(saved[p] + b"x")
        rc, out, err = cli_in(root, "judge", "--storage", db)
        assert rc == 2 and len(err.strip().splitlines()) >= 1, err
        last = err.strip().splitlines()[-1]
        assert "Traceback" not in err and "ql-quick" in last and "--no-holdout" in last, err
        rc, out, err = cli_in(root, "judge", "--storage", db, "--no-holdout")
        assert rc == 0, err  # the in-sample judgement reads only the storage
    finally:
        for p, data in saved.items():
            p.write_bytes(data)
