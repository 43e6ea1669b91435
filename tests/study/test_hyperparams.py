"""``--hyperparams`` values are checked before any study exists: a bad one gets one line
naming the key, the value and what was expected, and nothing is written."""

from __future__ import annotations

import pytest

from linkadapt.study.agents import get_algo, parse_hyperparams
from linkadapt.study.core import LinkadaptError


@pytest.mark.parametrize(("item", "expected"), [
    ("learning_rate=fast", "learning_rate='fast': expected a number in (0, 1]"),
    ("learning_rate=-1", "learning_rate=-1: expected a number in (0, 1]"),
    ("learning_rate=nan", "expected a number in (0, 1]"),
    ("net=[64,", "net='[64,': expected a list of layer widths"),
    ("net=[64, 0]", "expected a list of layer widths"),
    ("batch_size=0", "batch_size=0: expected an integer in [1, ∞)"),
    ("batch_size=64.0", "expected an integer"),
    ("gamma=1.5", "gamma=1.5: expected a number in [0, 1]"),
    ("gradient_steps=0", "an integer >= 1, or -1"),
    ("ent_coef=-0.1", "a number >= 0, 'auto' or 'auto_INIT'"),
    ("use_sde=1", "True or False"),
])
def test_bad_values_are_refused_in_one_line(item, expected):
    with pytest.raises(LinkadaptError) as e:
        parse_hyperparams(get_algo("sac"), [item])
    assert expected in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("item", ["learning_rate=3e-4", "net=[64, 64]", "batch_size=256",
                                  "gradient_steps=-1", "ent_coef=auto", "ent_coef=auto_0.1",
                                  "ent_coef=0.05", "gamma=0.99", "use_sde=False"])
def test_good_values_pass(item):
    assert parse_hyperparams(get_algo("sac"), [item])


def test_qls_own_keys_are_checked_too():
    with pytest.raises(LinkadaptError, match="bins=1: expected an integer in \\[2, ∞\\)"):
        parse_hyperparams(get_algo("ql"), ["bins=1"])


def test_the_cli_refuses_before_the_storage_or_results_exist(run_cli, tmp_path):
    rc, _, err = run_cli("run", "--algo", "sac", "--study", "s", "--storage",
                         f"sqlite:///{tmp_path}/s.db", "--results", str(tmp_path / "r"),
                         "--hyperparams", "learning_rate=fast", "--trials", "1")
    assert rc != 0 and "Traceback" not in err
    assert "learning_rate='fast': expected a number" in err
    assert not (tmp_path / "s.db").exists() and not (tmp_path / "r").exists()
