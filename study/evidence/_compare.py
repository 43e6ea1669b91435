"""``linkadapt compare``: the fronts of a few studies, on one scale, with their training cost
and the box a classical reference leaves open (library API: :func:`compare_studies`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from linkadapt.envs import TEST_STREAM, ScenarioConfig, episode_seeds, feasibility_edge
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import open_studies

#: The box's f1 bound, as a multiple of the reference's f1 (docs/results.md's "f1 at most
#: 1.5× fbl-la's").
BOX_F1_FACTOR = 1.5


def compare_studies(url: str, studies: Sequence[str], edge: str | None = "fbl-la") -> Any:
    """The :class:`analysis.FrontComparison` of ``studies`` in the storage ``url``.

    The studies must share their scenario, study seed and test episodes (the same test
    slots), else the comparison is refused. ``edge``: the reference whose feasibility edge on
    those slots bounds the box (f1 < 1.5× its f1, energy < its energy); None: no box.
    """
    from linkadapt.analysis import compare_fronts

    from ._table import load_trials

    if len(studies) < 2:
        raise LinkadaptError("compare needs at least two --study names")
    opened = open_studies(url, studies)
    metas = [ls.meta for ls in opened]
    key = [(m["scenario"], m["seed"], m["preset"]["test_episodes"]) for m in metas]
    if any(k != key[0] for k in key[1:]):
        raise LinkadaptError("the studies do not share their scenario, seed and test episodes: "
                             "their fronts are not on the same test slots")
    box = None
    if edge is not None:
        cfg = ScenarioConfig.from_dict(metas[0]["scenario"])
        seeds = episode_seeds(metas[0]["seed"], metas[0]["preset"]["test_episodes"], TEST_STREAM)
        try:
            e = feasibility_edge(edge, cfg, seeds)
        except ValueError as err:
            raise LinkadaptError(str(err)) from None
        if e.result is None:
            raise LinkadaptError(f"{edge} is infeasible over its whole range on these slots")
        s = e.result.summary
        box = (BOX_F1_FACTOR * s["f1"], s["energy_fraction"])
    return compare_fronts(load_trials(url, list(studies)), list(studies), box)
