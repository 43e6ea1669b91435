"""``import linkadapt`` in a fresh interpreter, outside the checkout: the installed facade."""

import json
import subprocess
import sys

import pytest

import envs
import study


def _fresh(code: str) -> subprocess.CompletedProcess[str]:
    # cwd="/" so the checkout's folders cannot shadow what is installed
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd="/")


def test_import_gives_the_version_and_the_entry_points() -> None:
    r = _fresh("""
import json, sys, importlib.metadata as md
import linkadapt, study, analysis, envs
same = {n: getattr(linkadapt, n) is getattr(m, n) for m, names in (
    (study, ["run_study", "StudyConfig", "evaluate", "EvalRequest", "open_study",
             "judge_studies"]),
    (analysis, ["write_report", "compare_fronts", "load_trials"]),
    (envs, ["InXLinkEnv", "ScenarioConfig", "simulate", "make_reference"])) for n in names}
missing = [n for n in linkadapt.__all__ if not hasattr(linkadapt, n)]
print(json.dumps({"version": linkadapt.__version__, "dist": md.version("linkadapt"),
                  "same": same, "missing": missing, "cli_loaded": "study.cli" in sys.modules}))
""")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["version"] == out["dist"] == study.__version__ != "0+unknown"
    assert all(out["same"].values()), out["same"]
    assert out["missing"] == []
    assert out["cli_loaded"] is False  # the CLI (thread pins, quiet Optuna) loads on main()


def test_main_runs_the_command_line() -> None:
    r = _fresh("import linkadapt; raise SystemExit(linkadapt.main(['--version']))")
    assert r.returncode == 0, r.stderr
    assert study.__version__ in r.stdout + r.stderr
    r = _fresh("import linkadapt; raise SystemExit(linkadapt.main(['run', '--algo', 'nope']))")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "nope" in r.stderr


def test_gymnasium_make_through_the_linkadapt_module() -> None:
    r = _fresh("import gymnasium as gym; env = gym.make('linkadapt:" + envs.ENV_ID + "'); "
               "obs, _ = env.reset(seed=0); print(env.spec.id, obs.shape)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] == envs.ENV_ID


def test_pyproject_maps_linkadapt_onto_the_facade() -> None:
    """The editable install above would hide a broken mapping until the next reinstall."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    st = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert (root / st["package-dir"]["linkadapt"] / "__init__.py").is_file()
    assert set(st["packages"]) == {"envs", "study", "analysis", "linkadapt"}
    # every package folder of the checkout is shipped (no subpackage forgotten)
    pkgs = {p.parent.relative_to(root).as_posix() for top in ("envs", "study", "analysis")
            for p in (root / top).rglob("__init__.py")}
    assert pkgs == {"envs", "study", "analysis", st["package-dir"]["linkadapt"]}


@pytest.mark.slow
def test_the_wheel_ships_linkadapt_and_every_module(tmp_path) -> None:
    from pathlib import Path
    from zipfile import ZipFile

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", "-w", str(tmp_path), str(root)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("linkadapt-*.whl")
    names = set(ZipFile(wheel).namelist())
    assert "linkadapt/__init__.py" in names
    for pkg in ("envs", "study", "analysis"):
        for f in (root / pkg).glob("*.py"):
            assert f"{pkg}/{f.name}" in names
    assert not any(n.startswith("study/_linkadapt/") for n in names)
