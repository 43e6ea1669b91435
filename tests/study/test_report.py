"""The trials table, fronts and report end to end on real Optuna storages (study loads the
table, analysis computes and draws)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import optuna
import pandas as pd
import pytest

from linkadapt.analysis import ReportError, compute_fronts, format_summary
from linkadapt.study import load_trials
from linkadapt.study import write_study_report as write_report

optuna.logging.set_verbosity(optuna.logging.WARNING)
LEARNER_SWEEP = "w1"


def _write_artifacts(adir: Path, rng: np.random.Generator, learner: bool, e: float) -> None:
    adir.mkdir(parents=True)
    n = 20
    avail = 1.0 - rng.uniform(0.0, 0.04, n)
    pd.DataFrame({
        "episode": np.arange(n), "seed": 10_000 + np.arange(n), "availability": avail,
        "unavailability": 1.0 - avail, "energy_fraction": np.clip(rng.normal(e, 0.05, n), 0, 1),
        "mean_reward": rng.normal(0, 1, n), "max_consecutive_outages": rng.integers(0, 6, n),
    }).to_csv(adir / "episodes.csv", index=False)  # fmt: skip
    pd.DataFrame({"length": [1, 2, 3, 5], "count": [40, 9, 3, 1]}).to_csv(
        adir / "bursts.csv", index=False
    )
    if learner:
        ep = np.arange(10)
        pd.DataFrame({"episode": ep, "mean_reward": -1 + 0.1 * ep}).to_csv(
            adir / "train_curve.csv", index=False
        )
    (adir / "metrics.json").write_text(json.dumps({"ok": True}))


def _add_study(
    url: str,
    root: Path,
    algo: str,
    trials: list[tuple[float, float, float]],
    rng: np.random.Generator,
    sweep: str | None = LEARNER_SWEEP,
    missing: tuple[int, ...] = (),
    fail: bool = False,
) -> None:
    """``trials``: (f1, energy_fraction, feasible_episode_fraction) per COMPLETE trial."""
    study = optuna.create_study(
        storage=url, study_name=f"default-{algo}", directions=["minimize", "minimize"]
    )
    study.set_user_attr("linkadapt", {
        "algo": algo, "preset": "quick", "space": "paper" if sweep == "w1" else "fixed",
        "scenario": {"w1": 0.3, "burst_th": 2, "availability_th": 0.98,
                     "feasible_fraction": 0.9},
        "sweep_param": sweep, "fixed_w1": None,
    })  # fmt: skip
    learner = sweep == "w1"
    for i, (f1, energy, frac) in enumerate((float(a), float(b), float(c)) for a, b, c in trials):
        t = study.ask()
        w1 = t.suggest_float("w1", 0.0, 1.0) if learner else 0.3
        if learner:
            t.suggest_float("learning_rate", 1e-4, 1e-2, log=True)
        elif sweep:
            t.suggest_float(sweep, 0.0, 10.0)
        adir = root / "artifacts" / algo / f"trial_{i:04d}"
        if i not in missing:
            _write_artifacts(adir, rng, learner, energy)
        attrs = {
            "w1": w1, "f1": f1, "energy_fraction": energy, "feasible_episode_fraction": frac,
            "feasible": frac >= 0.9, "mean_availability": 0.99, "mean_unavailability": 0.01,
            "unavailability_p90": 0.02, "max_consecutive_outages": 4, "mean_reward": -0.1,
            "test_episodes": 20, "test_slots_per_episode": 500,
            "f1_slots": int(round(f1 * 20 * 500)), "train_steps": 5000 if learner else 0,
            "train_seconds": 1.0, "train_ms_per_step": 0.2 + 0.01 * i if learner else 0.0,
            "test_seconds": 0.5, "wall_seconds": 1.5, "seed": i, "artifact_dir": str(adir),
        }  # fmt: skip
        for k, v in attrs.items():
            t.set_user_attr(k, v)
        t.set_constraint("availability", 0.9 - frac)
        study.tell(t, [f1, energy])
    if fail:
        study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)
        study.ask()  # left RUNNING


@pytest.fixture(scope="module")
def storage(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    root = tmp_path_factory.mktemp("study")
    url = f"sqlite:///{root / 'study.db'}"
    rng = np.random.default_rng(7)
    sac = [(0.0, 0.9, 0.95), (1e-4, 0.5, 0.92), (1e-3, 0.3, 0.91), (2e-3, 0.35, 0.93),
           (5e-3, 0.2, 0.9), (0.0, 0.95, 0.5), (1e-2, 0.6, 0.97)]  # fmt: skip
    _add_study(url, root, "sac", sac, rng, missing=(2,), fail=True)
    _add_study(url, root, "ppo", [(0.1, 0.2, 0.5), (0.2, 0.1, 0.3)], rng)  # none feasible
    _add_study(url, root, "mr", [(0.0, 1.0, 1.0)], rng, sweep=None)
    fbl = [(0.0, 0.7, 1.0), (1e-5, 0.4, 0.99), (3e-4, 0.25, 0.95), (1e-3, 0.22, 0.8)]
    _add_study(url, root, "fbl-la", fbl, rng, sweep="margin_db")
    return url, root


def test_load_trials(storage: tuple[str, Path]) -> None:
    url, _ = storage
    df = load_trials(url)
    assert len(df) == 7 + 2 + 2 + 1 + 4
    for col in ("study", "algo", "number", "state", "w1", "param", "param_value", "f1",
                "energy_fraction", "feasible_episode_fraction", "feasible", "artifact_dir",
                "train_ms_per_step", "hp_learning_rate", "f1_slots", "test_episodes"):  # fmt: skip
        assert col in df.columns, col
    sac = df[df["algo"] == "sac"]
    assert sorted(sac["state"].unique()) == ["COMPLETE", "FAIL", "RUNNING"]
    assert sac[sac["state"] == "FAIL"]["f1"].isna().all()
    assert not sac[sac["state"] != "COMPLETE"]["feasible"].any()  # no constraint → False
    complete = sac[sac["state"] == "COMPLETE"].sort_values("number")
    assert complete["feasible"].tolist() == [True, True, True, True, True, False, True]
    assert (complete["param"] == "w1").all()
    np.testing.assert_allclose(complete["param_value"], complete["w1"])
    fbl = df[df["algo"] == "fbl-la"]
    assert (fbl["param"] == "margin_db").all() and fbl["param_value"].notna().all()
    assert (fbl["w1"] == 0.3).all()
    assert fbl["feasible"].tolist() == [True, True, True, False]
    assert load_trials(url, ["default-mr"])["algo"].tolist() == ["mr"]
    with pytest.raises(ReportError):
        load_trials(url, ["nope"])


def test_compute_fronts(storage: tuple[str, Path]) -> None:
    df = load_trials(storage[0])
    fr = compute_fronts(df)
    assert fr.algos == ["sac", "ppo", "mr", "fbl-la"]
    s = fr.summary.set_index("algo")
    assert s.loc["ppo", "status"] == "no feasible trial" and s.loc["ppo", "feasible"] == 0
    assert s.loc["ppo", "hypervolume"] == 0.0
    # trial numbers are written as integers beside an algorithm without one (were "3.0")
    import io

    csv = pd.read_csv(io.StringIO(fr.summary.to_csv(index=False)), dtype=str)
    for col in ("min_energy_trial", "representative"):
        assert all(v.isdigit() for v in csv[col].dropna()) and csv[col].isna().any()
    sac = fr.fronts[fr.fronts["algo"] == "sac"].sort_values("number")
    # feasible sac trials 0,1,2,3,4,6: (2e-3, .35) and (1e-2, .6) dominated by (1e-3, .3)
    assert sac["number"].tolist() == [0, 1, 2, 3, 4, 6]
    assert sac["non_dominated"].tolist() == [True, True, True, False, True, False]
    assert s.loc["sac", "min_energy"] == 0.2 and s.loc["sac", "min_energy_f1"] == 5e-3
    assert fr.scale == (pytest.approx(1e-2), pytest.approx(1.0))  # max over all feasible
    # Representative = least 0.3·f1/s1 + 0.7·e/s2 among the non-dominated trials.
    nd = sac[sac["non_dominated"]]
    score = 0.3 * nd["f1"] / fr.scale[0] + 0.7 * nd["energy_fraction"] / fr.scale[1]
    assert s.loc["sac", "representative"] == nd["number"].to_numpy()[np.argmin(score)]
    rep = sac[sac["representative"]].iloc[0]
    assert rep["on_hull"] and rep["w1_low"] <= 0.3 <= rep["w1_high"]
    ref_hv = (1 - 0) * (1 - 0.9)  # a quick sanity bound: HV ≥ the trial-0 rectangle
    assert s.loc["sac", "hypervolume"] >= ref_hv
    assert s.loc["mr", "hypervolume"] == 0.0  # energy 1.0 is on the reference


def _pixel_std(path: Path) -> float:
    img = mpimg.imread(path)
    return float(np.asarray(img, dtype=float)[..., :3].std())


def _check_print_ready(png: Path, pdf: Path) -> None:
    """PNGs at >= 300 dpi (read back from the file), PDFs with no Type 3 font."""
    from PIL import Image

    with Image.open(png) as im:
        dpi = im.info.get("dpi", (0, 0))
    assert min(dpi) >= 299.5, dpi
    data = pdf.read_bytes()
    assert b"/Subtype /Type3" not in data and b"/Type3" not in data
    assert b"/FontFile2" in data  # the TrueType font is embedded


def test_write_report_end_to_end(
    storage: tuple[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    url, _ = storage
    monkeypatch.chdir(tmp_path)  # artifact_dir values are absolute: cwd must not matter
    res = write_report(url, out_dir=tmp_path / "report", formats=("png", "pdf"))
    out = tmp_path / "report"
    names = {p.name for p in res.files}
    for stem in ("pareto", "cdf_unavailability", "cdf_energy", "cdf_bursts", "train_reward"):
        for ext in ("png", "pdf"):
            assert f"{stem}.{ext}" in names and (out / f"{stem}.{ext}").stat().st_size > 0
        assert _pixel_std(out / f"{stem}.png") > 0.02, stem
    for name in ("trials.csv", "fronts.csv", "summary.csv", "train_time.csv", "REPORT.md"):
        assert (out / name).is_file(), name
    # no tuned study: REPORT.md says why importance.csv is only a header
    assert "no study sampled its hyperparameters" in (out / "REPORT.md").read_text()
    _check_print_ready(out / "pareto.png", out / "pareto.pdf")

    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 16
    assert {"study", "algo", "number", "state", "w1", "f1", "energy_fraction",
            "feasible_episode_fraction", "feasible", "f1_ucb", "feasible_frac_low",
            "feasible_frac_high"} <= set(trials.columns)  # fmt: skip
    fronts = pd.read_csv(out / "fronts.csv")
    assert {"algo", "number", "f1", "energy_fraction", "non_dominated", "on_hull", "w1_low",
            "w1_high"} <= set(fronts.columns)  # fmt: skip
    assert len(fronts) == int(trials["feasible"].sum()) == 6 + 1 + 3
    summary = pd.read_csv(out / "summary.csv")
    assert summary["algo"].tolist() == ["sac", "ppo", "mr", "fbl-la"]
    for col in (
        "trials",
        "complete",
        "feasible",
        "non_dominated",
        "hull_points",
        "hypervolume",
        "min_energy",
        "min_energy_f1",
        "representative",
        "train_ms_per_step_mean",
    ):
        assert col in summary.columns, col
    assert summary.set_index("algo").loc["ppo", "status"] == "no feasible trial"
    tt = pd.read_csv(out / "train_time.csv")
    assert {"algo", "ms_per_step_mean", "ms_per_step_std"} <= set(tt.columns)

    # The missing artifact (sac trial 2) is reported, not fatal.
    assert [(m.algo, m.number) for m in res.missing_artifacts] == [("sac", 2)]
    report = (out / "REPORT.md").read_text()
    assert "![pareto](pareto.png)" in report
    assert "no feasible trial" in report and "**ppo**" in report
    assert "trial_0002" in report
    assert "f1 = 1, energy_fraction = 1" in report
    assert "| sac |" in report
    saw = next(ln for ln in report.splitlines() if ln.startswith("What each saw: "))
    assert "sac: last pilot" in saw  # computed from the stored scenario of an old study

    text = format_summary(res.fronts.summary)
    assert len(text.splitlines()) == 2 + 4 and "no feasible trial" in text


def test_missing_representative_artifacts(tmp_path: Path) -> None:
    """Figures still draw when the representative's artifacts are all gone."""
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    rng = np.random.default_rng(3)
    _add_study(url, tmp_path, "td3", [(1e-3, 0.4, 1.0)], rng, missing=(0,))
    res = write_report(url, out_dir=tmp_path / "r")
    assert [m.number for m in res.missing_artifacts] == [0]
    assert res.missing_artifacts[0].missing == ("directory not found",)
    assert (tmp_path / "r" / "cdf_energy.png").is_file()


def test_report_errors(tmp_path: Path) -> None:
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    optuna.storages.RDBStorage(empty)  # schema, no study
    with pytest.raises(ReportError):
        write_report(empty, out_dir=tmp_path / "r")
    with pytest.raises(ReportError):
        write_report(f"sqlite:///{tmp_path / 'absent.db'}", out_dir=tmp_path / "r")
    assert not (tmp_path / "absent.db").exists()
    failed = f"sqlite:///{tmp_path / 'failed.db'}"
    study = optuna.create_study(storage=failed, directions=["minimize", "minimize"])
    study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)
    with pytest.raises(ReportError, match="no linkadapt study"):  # not one of ours: left out
        write_report(failed, out_dir=tmp_path / "r")
    study.set_user_attr("linkadapt", {"algo": "mr", "kind": "reference"})
    with pytest.raises(ReportError, match="no complete trial"):
        write_report(failed, out_dir=tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_report_says_in_words_when_a_best_point_is_constant_or_farms() -> None:
    from linkadapt.analysis._report import diagnostics_lines

    rows = [
        # sac: the feasible least-energy trial is constant (the first release's finding)
        dict(algo="sac", kind="sb3", number=0, state="COMPLETE", feasible=True,
             energy_fraction=0.26,
             constant_policy=True, outage_farming=False, obs_dependence_db=0.0),
        dict(algo="sac", kind="sb3", number=1, state="COMPLETE", feasible=False,
             energy_fraction=0.01,
             constant_policy=False, outage_farming=True, obs_dependence_db=3.0),
        # ddpg: nothing feasible, its cheapest trial farms outages
        dict(algo="ddpg", kind="sb3", number=0, state="COMPLETE", feasible=False,
             energy_fraction=5e-6,
             constant_policy=True, outage_farming=True, obs_dependence_db=0.0),
        dict(algo="td3", kind="sb3", number=4, state="COMPLETE", feasible=True,
             energy_fraction=0.03,
             constant_policy=False, outage_farming=False, obs_dependence_db=11.0),
        dict(algo="fbl-la", kind="reference", number=0, state="COMPLETE", feasible=True,
             energy_fraction=0.07,
             constant_policy=False, outage_farming=False, obs_dependence_db=5.0),
    ]
    text = "\n".join(diagnostics_lines(pd.DataFrame(rows)))
    assert "**sac**: its best feasible point, trial 0, is a constant policy" in text
    assert "1 of its 2 complete trials farm outages" in text
    assert ("**ddpg**: its trial nearest feasibility (none is feasible), trial 0, is a constant"
            in text)
    assert "**td3**: its best feasible point, trial 4, depends on its observation" in text
    assert "fbl-la" not in text  # references are not judged


def test_coinciding_curves_are_named() -> None:
    from linkadapt.analysis._report_md import coinciding

    a = np.array([0.0, 0.01, 0.02])
    got = coinciding({"genie": a, "mr": a[::-1].copy(), "fbl-la": a + 0.001, "olla": a + 0.001})
    assert got == [["genie", "mr"], ["fbl-la", "olla"]]
    assert coinciding({"x": a, "y": a + 1}) == []


@pytest.mark.parametrize("kind", ["sqlite", "journal", "postgres"])
def test_write_report_library_call_on_every_storage_kind(tmp_path: Path, kind: str,
                                                         request: pytest.FixtureRequest) -> None:
    """``write_report(URL)`` opens the storage as ``linkadapt`` does, a journal ``.log`` too."""
    from linkadapt.study import StudyConfig, run_study

    url = {"sqlite": f"sqlite:///{tmp_path}/s.db", "journal": str(tmp_path / "s.log"),
           "postgres": None}[kind]
    if url is None:
        url = request.getfixturevalue("pg_url")
    name = f"rep-{kind}-{tmp_path.name[-6:]}"
    run_study(StudyConfig(algo="fbl-la", study=name, storage=url, trials=2, test_episodes=5,
                          results=str(tmp_path / "r"), progress=False,
                          scenario=__import__("envs").ScenarioConfig(episode_slots=20)))
    res = write_report(url, studies=[name], out_dir=tmp_path / "rep")
    assert (tmp_path / "rep" / "REPORT.md").is_file() and len(res.trials) == 2


def test_training_curves_cover_every_complete_trial_feasible_or_not(
        storage: tuple[str, Path]) -> None:
    """ppo has no feasible trial: its curve is drawn all the same (it was dropped), as the
    median over its complete trials with quartiles, checked against a brute-force pass."""
    from linkadapt.analysis._report_info import training_curves

    df = load_trials(storage[0])
    curves = training_curves(df, {"sac", "ppo"}, set())
    assert set(curves) == {"sac", "ppo"}
    done = df[(df["algo"] == "ppo") & (df["state"] == "COMPLETE")]
    per = [pd.read_csv(Path(a) / "train_curve.csv") for a in done["artifact_dir"]]
    brute = np.median(np.stack([p["mean_reward"].to_numpy() for p in per]), axis=0)
    assert np.allclose(curves["ppo"]["mean_reward"], brute)
    assert (curves["ppo"]["trials"] == len(per)).all()
    assert (curves["ppo"]["q25"] <= curves["ppo"]["mean_reward"]).all()


def test_hv_const_box_is_bounded_by_the_best_feasible_const_trial(storage) -> None:
    """HV (const box): the area each front dominates inside the box of the least-energy
    feasible const trial, against brute force; NaN without a feasible const trial."""
    def brute_hypervolume(pts, ref):
        """Union of the boxes [x, rx] × [y, ry] of the points inside ref, strip by strip."""
        inside = [(x, y) for x, y in pts if x < ref[0] and y < ref[1]]
        xs = sorted({x for x, _ in inside} | {ref[0]})
        area = 0.0
        for lo, hi in zip(xs, xs[1:], strict=False):
            ys = [y for x, y in inside if x <= lo]
            area += (hi - lo) * (ref[1] - min(ys)) if ys else 0.0
        return area

    df = load_trials(storage[0])
    assert compute_fronts(df).summary["hv_const_box"].isna().all()  # no const here
    done = df[(df["state"] == "COMPLETE") & (df["algo"] == "sac") & df["feasible"]]
    box = (float(done["f1"].median()), float(done["energy_fraction"].median()))
    fake = done.iloc[:2].copy()
    fake["algo"] = "const"
    fake["f1"] = [box[0], box[0] * 2]
    fake["energy_fraction"] = [box[1], box[1] / 2]  # the least-energy one bounds the box
    fr = compute_fronts(pd.concat([df, fake], ignore_index=True))
    s = fr.summary.set_index("algo")
    inner = (box[0] * 2, box[1] / 2)
    pts = done[["f1", "energy_fraction"]].to_numpy(float)
    want = brute_hypervolume(pts, inner)
    assert s.loc["sac", "hv_const_box"] == pytest.approx(want, abs=1e-15)
    assert s.loc["sac", "hv_const_box"] < s.loc["sac", "hypervolume"]


def test_learner_label_keeps_backends_and_histories_apart() -> None:
    from linkadapt.study.evidence._table import learner_label

    assert learner_label({}, "sac") == "sac"  # a study from before backends
    assert learner_label({"backend": "sb3", "scenario": {"obs_history": 0}}, "sac") == "sac"
    assert learner_label({"backend": "sbx"}, "sac") == "sac-sbx"
    assert learner_label({"scenario": {"obs_history": 11}}, "sac") == "sac-h11"
    assert learner_label({"backend": "sbx", "scenario": {"obs_history": 3}}, "td3") \
        == "td3-sbx-h3"
    flag = {"obs_history": 10, "obs_change_flag": True}
    assert learner_label({"backend": "sbx", "scenario": flag}, "sac") == "sac-sbx-h10f"
    assert learner_label({"backend": "sbx", "scenario": flag, "w1_scale": "log"}, "sac") \
        == "sac-sbx-log-h10f"
    assert learner_label({"scenario": {"obs_change_flag": True}, "w1_scale": "linear"},
                         "sac") == "sac-flag"
    ctx = {**flag, "obs_change_periods": 3, "obs_level": True}
    assert learner_label({"scenario": ctx}, "sac") == "sac-h10fc3l"


def test_a_planned_learner_has_its_plan_label_everywhere() -> None:
    """One learner, one name: every learner entry of the built-in plans reports under its own
    label, budget twins (sac-sbx against sac-sbx-100k) and context learners included."""
    from linkadapt.study.evidence._plan import seed_plans
    from linkadapt.study.evidence._table import learner_label

    labels: dict[str, set[str]] = {}
    for p in seed_plans("sqlite:///x.db", "r"):
        c = p.config
        got = learner_label(c.metadata(), c.algo)
        assert got == p.learner, (p.config.study, got)
        labels.setdefault(got, set()).add(p.learner)
    assert all(len(v) == 1 for v in labels.values()), labels
