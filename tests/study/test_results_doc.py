"""docs/results.md rendering: the four rules and the ratios against brute force, on real
reference edges (a small scenario); a rebuild keeps nothing written by hand."""

import dataclasses
from pathlib import Path

import pytest

from linkadapt.envs import ScenarioConfig, episode_seeds
from linkadapt.study.evidence._judge import reference_rows, verdict
from linkadapt.study.evidence._results_doc import (
    LearnRow,
    ResultsInfo,
    SeedRow,
    render_markdown,
)


@pytest.fixture(scope="module")
def refs():
    return reference_rows(ScenarioConfig(episode_slots=200), episode_seeds(0, 40))


def _trial(e: float, f1: float = 1e-3, feasible: bool = True, dep: float = 5.0, **kw):
    return {"energy_fraction": e, "f1": f1, "feasible": feasible,
            "feasible_episode_fraction": 0.95 if feasible else 0.8, "obs_dependence_db": dep,
            "train_steps": 50_000, "artifact_dir": "x", **kw}


def test_verdict_is_the_four_rules(refs) -> None:
    e_const, e_fbl = refs["const"].summary["energy_fraction"], refs["fbl-la"].summary[
        "energy_fraction"]
    assert e_fbl < e_const
    assert verdict(_trial(e_fbl * 0.5), refs) == []
    assert verdict(_trial(e_fbl * 0.5, feasible=False), refs) == ["infeasible"]
    assert verdict(_trial(e_fbl), refs) == ["does not beat fbl-la"]  # a tie does not beat
    assert verdict(_trial(e_const), refs) == ["does not beat const", "does not beat fbl-la"]
    assert verdict(_trial(e_fbl * 0.5, dep=0.5), refs) == ["action ignores the observation"]
    assert verdict(_trial(e_fbl * 0.5, constant_policy=True), refs) == [
        "action ignores the observation"]
    assert verdict(_trial(0.0, outage_farming=True), refs) == ["farms outages"]


def _info(refs) -> ResultsInfo:
    e_fbl = refs["fbl-la"].summary["energy_fraction"]
    info = ResultsInfo(ScenarioConfig(episode_slots=200), 40, refs, storage="sqlite:///x.db")
    info.learners = [
        LearnRow("sac/aligned", _trial(0.4 * e_fbl), None, 5, 3),
        LearnRow("td3/aligned", None, _trial(0.2 * e_fbl, feasible=False), 4, 0),
        LearnRow("ppo/aligned", None, None, 0, 0),
        LearnRow("sac/paper", _trial(1.5 * e_fbl, dep=0.1), None, 1, 1),
    ]
    info.seeds = [SeedRow("sac/aligned", 0.35, [0.03, 0.05, 0.04], [True, True, False])]
    info.ablation_w1 = 0.35
    info.ablations = [LearnRow("ablation/linear", _trial(2 * e_fbl), None, 1, 1),
                      LearnRow("ablation/none", None, None, 0, 0)]
    info.holdout = {"fbl-la": {"energy_fraction": 0.08, "f1": 1e-3,
                               "feasible_episode_fraction": 0.9, "feasible": True},
                    "sac/aligned": {"energy_fraction": 0.04, "f1": 2e-3,
                                    "feasible_episode_fraction": 0.93, "feasible": True}}
    return info


def _row(md: str, label: str, section: str) -> list[str]:
    part = md.split(section, 1)[1].split("\n## ", 1)[0]
    line = next(ln for ln in part.splitlines() if ln.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip().strip("|").split(" | ")]


def test_markdown_ratios_and_verdicts_against_brute_force(refs) -> None:
    info = _info(refs)
    md = render_markdown(info)
    e_fbl = refs["fbl-la"].summary["energy_fraction"]
    f1_fbl = refs["fbl-la"].summary["f1"]
    e_genie = refs["genie"].summary["energy_fraction"]
    best = "## Best feasible trial"
    sac = _row(md, "sac/aligned", best)
    assert float(sac[4]) == pytest.approx(0.4, abs=0.005)  # × fbl-la
    assert float(sac[5]) == pytest.approx(0.4 * e_fbl / e_genie, abs=0.05)  # × genie
    assert float(sac[7]) == pytest.approx(1e-3 / f1_fbl, abs=0.005)
    assert sac[-1] == "counts"
    td3 = _row(md, "td3/aligned", best)
    assert td3[-1].startswith("no feasible trial (closest shown): infeasible")
    assert _row(md, "ppo/aligned", best)[3] == "not run"
    paper = _row(md, "sac/paper", best)[-1]
    assert "does not beat fbl-la" in paper and "action ignores the observation" in paper
    # the verdict section: only aligned learners, target at ≤ 0.5× fbl-la
    verdicts = md.split("## Verdict", 1)[1].split("\n## ", 1)[0]
    assert "**sac**: 0.40× fbl-la's energy" in verdicts and "target met" in verdicts
    assert "**td3**: no feasible trial in 4" in verdicts and "paper" not in verdicts
    for name in ("mr", "genie", "fbl-la", "olla", "const"):
        assert _row(md, name, "## References")
    assert _row(md, "sac/aligned", "## Out of sample")[2] == "0.50"  # 0.04 / 0.08
    seeds = _row(md, "sac/aligned", "## Seed spread")
    assert seeds[3:7] == ["2/3", "0.0400", "0.0300", "0.0500"]
    assert float(seeds[7]) == pytest.approx(0.04 / e_fbl, abs=0.005)
    assert _row(md, "ablation/linear", "## Ablation")[-1] == "does not beat fbl-la"
    assert _row(md, "ablation/none", "## Ablation")[1] == "not run"


def test_markdown_without_optional_sections_or_an_fbl_la_edge(refs) -> None:
    info = _info(refs)
    info.seeds, info.ablations, info.holdout = [], [], {}
    md = render_markdown(info)
    assert "## Seed spread" not in md and "## Ablation" not in md and "Out of sample" not in md
    info.refs = {k: v for k, v in refs.items() if k != "fbl-la"}
    md = render_markdown(info)  # fbl-la found no edge: no ratios, no crash
    assert "## Verdict" not in md
    assert _row(md, "sac/aligned", "## Best feasible trial")[4] == "–"
    fbl = refs["fbl-la"]
    info.refs = {**refs, "fbl-la": dataclasses.replace(fbl, summary={**fbl.summary, "f1": 0.0})}
    row = _row(render_markdown(info), "sac/aligned", "## Best feasible trial")
    assert row[7] == "–" and row[4] != "–"  # f1 ratio to a zero f1: "–", energy ratio kept


def test_a_rebuild_holds_only_what_the_generator_writes(tmp_path: Path, monkeypatch) -> None:
    from linkadapt.study.evidence import _results_doc

    doc = tmp_path / "results.md"
    doc.write_text("old generated\n## Update, by hand\n\nan appended session log\n")
    monkeypatch.setattr(_results_doc, "results_info", lambda url, results: "INFO")
    monkeypatch.setattr(_results_doc, "render_markdown", lambda info: f"generated from {info}\n")
    _results_doc.write_results("sqlite:///unused.db", str(doc), str(tmp_path))
    assert doc.read_text() == "generated from INFO\n"
