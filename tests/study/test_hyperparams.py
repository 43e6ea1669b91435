"""``--hyperparams KEY=VALUE`` (rl-zoo's ``--hyperparams``): set on top of the space, stored
with the study, locked on resume, and what the trained model really used; and SB3's standard
logs beside it (real SB3 training)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pandas as pd
import pytest

ARGS = ["--train-episodes", "4", "--test-episodes", "3", "--set", "episode_slots=50",
        "--no-progress"]


def test_overrides_reach_the_model_and_are_locked(run_cli, tmp_path: Path) -> None:
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    base = ["run", "--algo", "sac", "--storage", db, "--study", "h", "--results", str(res),
            *ARGS]
    rc, out, err = run_cli(*base, "--trials", "1", "--hyperparams", "learning_rate=5e-4",
                           "--hyperparams", "batch_size=32", "--hyperparams", "net=[32, 32]",
                           timeout=300)
    assert rc == 0, err
    trial = json.loads((res / "h" / "trial-0" / "trial.json").read_text())
    hp = trial["hyperparameters"]
    assert hp["learning_rate"] == 5e-4 and hp["batch_size"] == 32 and hp["net"] == [32, 32]
    with zipfile.ZipFile(res / "h" / "trial-0" / "model.zip") as z:
        data = json.loads(z.read("data"))
    assert data["batch_size"] == 32 and data["learning_rate"] == 5e-4
    assert data["policy_kwargs"]["net_arch"]["pi"] == [32, 32]
    # SB3's standard logs beside the model, as rl-zoo users look for them: monitor.csv
    # (Monitor: one row per training episode) and progress.csv (SB3's logger)
    folder = res / "h" / "trial-0"
    monitor = pd.read_csv(folder / "monitor.csv", skiprows=1)  # first line: a JSON header
    assert list(monitor.columns[:3]) == ["r", "l", "t"] and list(monitor["l"]) == [50] * 4
    progress = pd.read_csv(folder / "progress.csv")
    assert int(progress["time/total_timesteps"].iloc[-1]) == 200
    assert len(pd.read_csv(folder / "train_curve.csv")) == 4  # the same four episodes
    # a resume with other overrides would mix two settings in one study
    rc, out, err = run_cli(*base, "--trials", "2", "--hyperparams", "learning_rate=1e-3")
    assert rc == 2 and "different hyperparams" in err and len(err.strip().splitlines()) == 1
    # the same overrides resume
    rc, out, err = run_cli(*base, "--trials", "2", "--hyperparams", "learning_rate=5e-4",
                           "--hyperparams", "batch_size=32", "--hyperparams", "net=[32, 32]",
                           timeout=300)
    assert rc == 0, err


def test_an_unknown_hyperparameter_is_refused_with_the_closest_name(run_cli,
                                                                   tmp_path: Path) -> None:
    rc, out, err = run_cli("run", "--algo", "ql", "--hyperparams", "alhpa=0.2", *ARGS)
    assert rc == 2 and err.strip() == \
        "linkadapt: error: ql has no hyperparameter 'alhpa'; did you mean 'alpha'?"
    assert not (tmp_path / "results").exists()


def test_device_is_checked_in_one_line_and_auto_trains_where_it_can(run_cli,
                                                                     tmp_path: Path) -> None:
    import torch

    res = tmp_path / "res"
    base = ["run", "--algo", "sac", "--storage", f"sqlite:///{tmp_path / 's.db'}",
            "--results", str(res), "--trials", "1", "--train-episodes", "1",
            "--test-episodes", "2", "--set", "episode_slots=50", "--no-progress"]
    rc, out, err = run_cli(*base, "--device", "tpu")
    assert rc == 2 and "unknown --device 'tpu'" in err and not res.exists()
    if not torch.cuda.is_available():
        rc, out, err = run_cli(*base, "--device", "cuda")
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "sees no CUDA device" in err
        assert not res.exists()
    rc, out, err = run_cli(*base, "--device", "auto", "--study", "dev", timeout=300)
    assert rc == 0, err
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert json.loads((res / "dev" / "trial-0" / "trial.json").read_text())["device"] == want


def test_eval_freq_keeps_evaluations_and_best_model_and_leaves_training_alone(
        run_cli, tmp_path: Path) -> None:
    """SB3's EvalCallback on linkadapt's metrics, on validation episodes: the trial it rides
    on trains and tests exactly as without it (same seed, same numbers)."""
    res = tmp_path / "res"
    base = ["run", "--algo", "sac", "--storage", f"sqlite:///{tmp_path / 's.db'}",
            "--results", str(res), "--trials", "1", "--seed", "3", *ARGS]
    rc, _, err = run_cli(*base, "--study", "plain", timeout=300)
    assert rc == 0, err
    rc, _, err = run_cli(*base, "--study", "val", "--eval-freq", "100", "--eval-episodes", "2",
                         timeout=300)
    assert rc == 0, err
    ev = pd.read_csv(res / "val" / "trial-0" / "evaluations.csv")
    assert list(ev["timesteps"]) == [100, 200]
    assert set(ev.columns) >= {"mean_reward", "energy_fraction", "f1",
                               "feasible_episode_fraction"}
    assert zipfile.is_zipfile(res / "val" / "trial-0" / "best_model.zip")
    metrics = [json.loads((res / s / "trial-0" / "metrics.json").read_text())
               for s in ("plain", "val")]
    assert metrics[0]["energy_fraction"] == metrics[1]["energy_fraction"]
    assert metrics[0]["f1"] == metrics[1]["f1"]
    rc, _, err = run_cli("run", "--algo", "ql", "--eval-freq", "100", *ARGS)
    assert rc == 2 and "--eval-freq applies to SB3 learners" in err


def test_resolved_settings_are_locked_and_absent_ones_are_not_checked():
    """A change of a space's values (a later release) cannot mix two learners in one study;
    a study stored before the settings were locked stays resumable."""
    from linkadapt.study.core import LinkadaptError
    from linkadapt.study.run import StudyConfig
    from linkadapt.study.run._config import check_metadata

    want = StudyConfig(algo="ql", space="aligned").metadata()
    assert want["settings"]["bins"] == "quantile"
    old = {**want, "settings": {**want["settings"], "alpha": 0.1}}
    with pytest.raises(LinkadaptError, match=r"settings \(alpha: 0.1 -> 0.01\)"):
        check_metadata(old, want, "q")
    check_metadata({k: v for k, v in want.items() if k != "settings"}, want, "q")
    check_metadata(want, want, "q")
    # overrides and the backend are part of them; tune samples them, so none are locked
    sbx = StudyConfig(algo="sac", space="aligned", backend="sbx",
                      hyperparams=("net=(32, 32)",)).metadata()["settings"]
    assert sbx["net"] == [32, 32] and sbx["backend"] == "sbx"
    assert StudyConfig(algo="sac", space="tune").metadata()["settings"] is None
