"""``import linkadapt`` in a fresh interpreter, outside the checkout: the one installed package."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from linkadapt import envs, study

ROOT = Path(__file__).resolve().parents[1]
#: What the wheel installs: one top-level package and its sub-packages, nothing generic.
PACKAGES = {"linkadapt", "linkadapt.envs", "linkadapt.analysis", "linkadapt.study",
            *(f"linkadapt.study.{p}" for p in
              ("core", "storage", "artifacts", "agents", "run", "evidence", "cli")),
            "linkadapt.plans"}


def _fresh(code: str, cwd: str = "/") -> subprocess.CompletedProcess[str]:
    # cwd="/" so the checkout's folders cannot shadow what is installed
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def test_import_gives_the_version_and_the_entry_points() -> None:
    r = _fresh("""
import json, sys, importlib.metadata as md
import linkadapt
from linkadapt import analysis, envs, study
same = {n: getattr(linkadapt, n) is getattr(m, n) for m, names in (
    (study, ["run_study", "StudyConfig", "evaluate", "EvalRequest", "open_study",
             "judge_studies", "load_trials", "write_study_report"]),
    (analysis, ["write_report", "compare_fronts"]),
    (envs, ["InXLinkEnv", "ScenarioConfig", "simulate", "make_reference"])) for n in names}
missing = [n for n in linkadapt.__all__ if not hasattr(linkadapt, n)]
print(json.dumps({"version": linkadapt.__version__, "dist": md.version("linkadapt"),
                  "same": same, "missing": missing,
                  "cli_loaded": "linkadapt.study.cli" in sys.modules,
                  "torch_loaded": "torch" in sys.modules}))
""")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["version"] == out["dist"] == study.__version__ != "0+unknown"
    assert all(out["same"].values()), out["same"]
    assert out["missing"] == []
    assert out["cli_loaded"] is False  # the CLI (thread pins, quiet Optuna) loads on main()
    assert out["torch_loaded"] is False  # SB3 and torch load with the first SB3 name used


def test_the_generic_names_are_not_installed() -> None:
    r = _fresh("import importlib.util as u; "
               "print([n for n in ('envs', 'study', 'analysis') if u.find_spec(n)])")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_a_users_own_analysis_envs_and_study_do_not_shadow_linkadapt(tmp_path: Path) -> None:
    """A folder holding ``analysis.py``, ``envs/`` and ``study.py``: ``import linkadapt`` (run
    from there, so the folder is first on sys.path) still gets the toolkit."""
    (tmp_path / "analysis.py").write_text("raise ImportError('the user analysis.py')\n")
    (tmp_path / "study.py").write_text("raise ImportError('the user study.py')\n")
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "__init__.py").write_text("raise ImportError('the user envs')\n")
    r = _fresh("import linkadapt; from linkadapt import compare_fronts, ScenarioConfig; "
               "print(linkadapt.__file__)", cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert str(tmp_path) not in r.stdout


def test_main_runs_the_command_line() -> None:
    r = _fresh("import linkadapt; raise SystemExit(linkadapt.main(['--version']))")
    assert r.returncode == 0, r.stderr
    assert study.__version__ in r.stdout + r.stderr
    r = _fresh("import linkadapt; raise SystemExit(linkadapt.main(['run', '--algo', 'nope']))")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "nope" in r.stderr
    r = subprocess.run([sys.executable, "-m", "linkadapt", "--version"], capture_output=True,
                       text=True, timeout=120, cwd="/")
    assert r.returncode == 0 and study.__version__ in r.stdout + r.stderr, r.stderr


def test_gymnasium_make_through_the_linkadapt_module() -> None:
    r = _fresh("import gymnasium as gym; env = gym.make('linkadapt:" + envs.ENV_ID + "'); "
               "obs, _ = env.reset(seed=0); print(env.spec.id, obs.shape)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] == envs.ENV_ID


def test_pyproject_maps_every_package_folder() -> None:
    """The editable install would hide a broken mapping until the next reinstall."""
    st = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert set(st["packages"]) == PACKAGES
    dirs = st["package-dir"]
    assert dirs == {"linkadapt": "study/_linkadapt", "linkadapt.envs": "envs",
                    "linkadapt.analysis": "analysis", "linkadapt.study": "study",
                    "linkadapt.plans": "plans"}
    # the built-in evidence plans are data files shipped with the package
    assert st["package-data"] == {"linkadapt.plans": ["*.toml"]}
    # every package folder of the checkout is shipped (no sub-package forgotten)
    found = {p.parent.relative_to(ROOT).as_posix()
             for top in ("envs", "study", "analysis", "plans")
             for p in (ROOT / top).rglob("__init__.py")}
    mapped = {dirs["linkadapt"]} | {
        (dirs["linkadapt." + n.split(".")[1]] + "/" + "/".join(n.split(".")[2:])).rstrip("/")
        for n in PACKAGES if n != "linkadapt"}
    assert found == mapped


@pytest.mark.slow
def test_the_wheel_holds_linkadapt_alone(tmp_path: Path) -> None:
    from zipfile import ZipFile

    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", "-w", str(tmp_path), str(ROOT)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("linkadapt-*.whl")
    names = set(ZipFile(wheel).namelist())
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"linkadapt"}
    assert "linkadapt/__init__.py" in names and "linkadapt/__main__.py" in names
    for pkg, folder in (("envs", "envs"), ("analysis", "analysis"), ("study", "study")):
        for f in (ROOT / folder).rglob("*.py"):
            rel = f.relative_to(ROOT / folder).as_posix()
            if not rel.startswith("_linkadapt/"):
                assert f"linkadapt/{pkg}/{rel}" in names, rel
    assert not any(n.startswith("linkadapt/study/_linkadapt/") for n in names)
    top = [n for n in (ZipFile(wheel).read(n).decode() for n in names
                       if n.endswith("top_level.txt"))]
    assert all(t.split() == ["linkadapt"] for t in top)


def test_the_installed_package_says_its_license_and_authors() -> None:
    """`pip show linkadapt` names its license and authors, and the license text ships."""
    from importlib.metadata import metadata

    md = metadata("linkadapt")
    assert md["License-Expression"] == "MIT"
    assert "linkadapt developers" in (md["Author"] or md["Author-email"] or "")
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
