"""optuna-dashboard over a real linkadapt storage: its JSON API shows each trial's constraint
and, through ``linkadapt dashboard``'s app, only feasible trials as best; metric names and
artifacts are registered the Optuna way."""

from __future__ import annotations

import io
import json
from pathlib import Path

import optuna
import pytest

from linkadapt.study.storage import trial_attrs
from linkadapt.study.storage._open import open_storage

pytest.importorskip("optuna_dashboard", reason="optuna-dashboard is a test extra")


def _get(app, path: str) -> dict:
    """One GET through the WSGI app; its JSON body."""
    status: list[str] = []
    environ = {"REQUEST_METHOD": "GET", "PATH_INFO": path.split("?")[0],
               "QUERY_STRING": path.partition("?")[2], "SERVER_NAME": "t", "SERVER_PORT": "80",
               "wsgi.input": io.BytesIO(), "wsgi.url_scheme": "http", "wsgi.errors": io.StringIO()}
    body = b"".join(app(environ, lambda s, h, exc_info=None: status.append(s)))
    assert status[0].startswith("200"), (status, body[:200])
    return json.loads(body)


@pytest.fixture(scope="module")
def fbl_study(tmp_path_factory, cli_in):
    """An fbl-la study with feasible and infeasible trials (its margin is sampled)."""
    root = tmp_path_factory.mktemp("dash")
    db = f"sqlite:///{root / 's.db'}"
    rc, out, err = cli_in(root, "run", "--algo", "fbl-la", "--trials", "8", "--storage", db,
                          "--results", str(root / "res"), "--test-episodes", "40",
                          "--set", "episode_slots=100", "--no-progress")
    assert rc == 0, err
    st = optuna.load_study(study_name="fbl-la-quick", storage=open_storage(db))
    feasible = {t.number for t in st.trials if t.constraints and
                all(v <= 0 for v in t.constraints.values())}
    assert 0 < len(feasible) < 8, "the study needs both kinds of trial"
    return root, db, st


def test_dashboard_api_shows_constraints_and_feasible_best_trials(fbl_study):
    from linkadapt.study.evidence._dashboard import dashboard_app

    root, db, st = fbl_study
    app = dashboard_app(db, root / "res")
    (summary,) = _get(app, "/api/studies")["study_summaries"]
    detail = _get(app, f"/api/studies/{summary['study_id']}?after=0")
    by_number = {t.number: t for t in st.trials}
    for t in detail["trials"]:
        assert t["constraints"] == [by_number[t["number"]].constraints["availability"]]
    best = sorted(t["number"] for t in detail["best_trials"])
    assert best == sorted(t.number for t in st.best_trials)  # Optuna's own feasible front
    assert all(by_number[n].constraints["availability"] <= 0 for n in best)
    assert detail["objective_names"] == ["f1", "energy_fraction"]  # no "Objective 0/1"


def test_plain_optuna_views_stay_right(fbl_study):
    """The legacy list adds no second verdict: Optuna's constraints agree, key by key."""
    _, _, st = fbl_study
    for t in st.trials:
        c = t.constraints
        assert set(c) == {"0", "availability"} and c["0"] == c["availability"]
    assert st.metric_names == ["f1", "energy_fraction"]


def test_artifacts_are_registered_with_optuna(fbl_study):
    root, db, st = fbl_study
    t = st.trials[0]
    metas = optuna.artifacts.get_all_artifact_meta(t, storage=open_storage(db))
    names = sorted(m.filename for m in metas)
    assert names == sorted(p.name for p in Path(trial_attrs(t)["artifact_dir"]).iterdir()
                           if not p.name.startswith("."))
    assert (root / "res" / ".artifacts").is_dir()
    # Linked, not copied: the Artifacts tab costs no second copy of the trial's files.
    model = Path(trial_attrs(t)["artifact_dir"]) / "model.json"
    assert model.stat().st_nlink == 2


def test_dashboard_command_without_a_storage_is_one_line(tmp_path, run_cli):
    rc, out, err = run_cli("dashboard", "--storage", f"sqlite:///{tmp_path / 'none.db'}")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "none.db").exists()
