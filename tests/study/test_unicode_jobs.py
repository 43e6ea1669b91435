"""``--jobs 2`` with names that are not ASCII: loky's resource tracker encodes its folder's
path as ASCII, so such a run keeps joblib's folder under an ASCII temporary path."""

from __future__ import annotations

from pathlib import Path

from linkadapt.study.run._recovery import joblib_folder


def test_a_non_ascii_folder_gets_an_ascii_joblib_folder(tmp_path: Path) -> None:
    plain = joblib_folder(tmp_path / "s")
    assert plain.parent == tmp_path / "s"
    odd = joblib_folder(tmp_path / "ré" / "ét")
    assert str(odd).isascii() and odd == joblib_folder(tmp_path / "ré" / "ét")  # stable
    assert odd != joblib_folder(tmp_path / "ré" / "ét2")


def test_jobs_2_runs_a_study_named_et_in_a_folder_named_re(run_cli, tmp_path: Path) -> None:
    rc, out, err = run_cli("run", "--algo", "ql", "--study", "ét", "--jobs", "2", "--trials",
                           "2", "--preset", "quick", "--storage", f"sqlite:///{tmp_path}/u.db",
                           "--results", str(tmp_path / "ré"))
    assert rc == 0, err
    assert "2/2 complete" in out + err and "UnicodeEncodeError" not in err
    assert {p.name for p in (tmp_path / "ré" / "ét").glob("trial-*")} == {"trial-0", "trial-1"}
