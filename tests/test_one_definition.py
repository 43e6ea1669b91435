"""A name two packages share is defined once: the references' roles and the learners' labels."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRODUCT = [p for d in ("envs", "analysis", "study") for p in (ROOT / d).rglob("*.py")]
_REF = r'"(?:genie|fbl-la|olla|const|causal|causal-h|causal-ctx)"'
#: A literal tuple or list of two or more reference names: a list of references by role.
_LIST = re.compile(rf"[(\[]\s*{_REF}\s*,\s*{_REF}")


def test_reference_lists_live_in_the_one_roles_table() -> None:
    found = [f"{p.relative_to(ROOT)}:{i}" for p in PRODUCT
             for i, line in enumerate(p.read_text().splitlines(), 1)
             if _LIST.search(line) and p.name != "_verdict.py"]
    assert not found, found


def test_learner_labels_are_derived_in_one_function() -> None:
    # learner_label is the one function that names a study's learner; nothing else builds
    # "-sbx" / "-h{k}" suffixes
    builders = [f"{p.relative_to(ROOT)}:{i}" for p in PRODUCT
                for i, line in enumerate(p.read_text().splitlines(), 1)
                if re.search(r'f"-h\{|\+= f"-\{backend\}"|"-sbx"', line)
                and p.name != "_table.py"]
    assert not builders, builders
