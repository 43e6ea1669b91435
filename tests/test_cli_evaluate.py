"""``linkadapt evaluate`` through a subprocess: JSON output and one-line user errors."""

import json
import os
import subprocess

from conftest import cli_process

KEYS = {
    "energy_fraction", "f1", "feasible_episode_fraction", "feasible", "mean_unavailability",
    "unavailability_p90", "max_consecutive_outages", "mean_reward", "episodes", "steps", "seed",
}


def _cli(*args):
    return cli_process(os.getcwd(), *args, timeout=120)


def test_evaluate_mr_json():
    p = _cli("evaluate", "--policy", "mr", "--episodes", "50", "--json")
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert isinstance(out, dict) and KEYS <= set(out)
    assert out["energy_fraction"] == 1.0 and out["episodes"] == 50 and out["steps"] == 500
    assert out["seed"] == 0 and out["feasible"] is True


def test_evaluate_params_and_sets():
    p = _cli("evaluate", "--policy", "fbl-la", "--param", "margin_db=2", "--episodes", "5",
             "--steps", "40", "--set", "activation=0.5", "--seed", "3", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["steps"] == 40 and out["seed"] == 3 and 0 < out["energy_fraction"] < 1


BAD = [
    ["--policy", "nope"],
    ["--policy", "mr", "--set", "bogus_key=1"],
    ["--policy", "mr", "--set", "m_min=-5"],
    ["--policy", "mr", "--set", "zeta_min_db=30"],  # above zeta_max_db = 20
    ["--policy", "mr", "--set", "activation=0"],
    ["--policy", "mr", "--set", "activation=abc"],
    ["--policy", "mr", "--set", "noequals"],
    ["--policy", "fbl-la", "--param", "margin_db"],
    ["--policy", "fbl-la", "--param", "margin_db=x"],
    ["--policy", "mr", "--param", "margin_db=1"],
    ["--policy", "mr", "--episodes", "0"],
    ["--model", "/nonexistent/trial", "--episodes", "2"],
]


def test_bad_input_one_line_error():
    """Each bad input: exactly one line on stderr, no traceback, non-zero exit (run in parallel)."""
    from concurrent.futures import ThreadPoolExecutor

    def one(args: list[str]) -> subprocess.CompletedProcess:
        extra = [] if "--episodes" in args else ["--episodes", "2", "--steps", "5"]
        return _cli("evaluate", *args, *extra)

    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = list(pool.map(one, BAD))
    for args, proc in zip(BAD, procs, strict=True):
        out, err = proc.stdout, proc.stderr
        assert proc.returncode != 0, args
        lines = err.strip().splitlines()
        assert len(lines) == 1, (args, err)
        assert "Traceback" not in err and lines[0].startswith("linkadapt: error:"), (args, err)
        assert out == "", args
