"""Information sets: what a policy observes, declared as data, so that a learner is set against
the best classical rule that saw no more than it did (docs/model.md §3.4).

An information set is a frozenset of atoms, each a piece of the causal past a real
transmitter has (its own pilots and ACK/NACKs) or, for the genie alone, the present:

- ``("pilots", k)``: the last k pilots g_{t−1}, …, g_{t−k} (k = 1: the last pilot);
- ``("phase", K)``: whether the pilot changed at this slot's phase in each of the last K
  periods (P = lcm(coherence, l)); K = 1 is the change flag;
- ``("jump",)``: the size of the change at this phase one period ago;
- ``("level", W)``: the mean of the last W + 1 pilots (W = 0: of the whole episode so far);
- ``("run",)``: the current outage-run length (from its ACK/NACKs);
- ``("acks",)``: every past ACK/NACK of the episode;
- ``("past",)``: everything above, the whole causal past (a recurrent policy);
- ``("now",)``: the current slot's g (the genie: the limit, not a causal policy).

:func:`covers` says whether one set holds everything another does, an atom being held when
some atom of the first computes it: 11 pilots hold the flag of P = 10 (it compares g_{t−10}
with g_{t−11}), the phase over 3 periods holds the flag, the whole past holds every causal
atom. :func:`describe` names a set in words for tables.
"""

from __future__ import annotations

from collections.abc import Iterable

from ._config import ScenarioConfig

Atom = tuple
Information = frozenset


def information(*atoms: Atom) -> Information:
    """An information set of ``atoms``; an unknown atom is a ValueError naming the choices."""
    for a in atoms:
        if not a or a[0] not in _ARITY or len(a) != _ARITY[a[0]]:
            raise ValueError(f"unknown information atom {a!r} (choose from "
                             f"{', '.join(_FORMS)})")
    return frozenset(atoms)


_ARITY = {"pilots": 2, "phase": 2, "jump": 1, "level": 2, "run": 1, "acks": 1, "past": 1,
          "now": 1}
_FORMS = ("('pilots', k)", "('phase', K)", "('jump',)", "('level', W)", "('run',)",
          "('acks',)", "('past',)", "('now',)")


def _holds(have: Information, atom: Atom, period: int) -> bool:
    """Whether ``have`` computes ``atom`` (P = ``period``)."""
    kind = atom[0]
    if atom in have:
        return True
    if kind == "now":
        return False
    if ("past",) in have:
        return True
    pilots = max((a[1] for a in have if a[0] == "pilots"), default=0)
    if kind == "pilots":
        return pilots >= atom[1]
    if kind == "phase":
        return (pilots >= atom[1] * period + 1
                or any(a[0] == "phase" and a[1] >= atom[1] for a in have))
    if kind == "jump":
        return pilots >= period + 1
    if kind == "level":
        return atom[1] > 0 and pilots >= atom[1] + 1
    if kind == "run":
        return ("acks",) in have
    return False


def covers(have: Information, need: Information, period: int) -> bool:
    """Whether a policy seeing ``have`` can compute everything a policy seeing ``need`` uses."""
    return all(_holds(have, a, period) for a in need)


def describe(info: Information) -> str:
    """The set in words, most basic first: 'last 11 pilots, change phase (3 periods), ...'."""
    words = []
    for a in sorted(info, key=lambda a: (_ORDER.index(a[0]), a[1:])):
        kind = a[0]
        if kind == "pilots":
            words.append("last pilot" if a[1] == 1 else f"last {a[1]} pilots")
        elif kind == "phase":
            words.append("change flag" if a[1] == 1 else f"change phase ({a[1]} periods)")
        elif kind == "jump":
            words.append("size of the change a period ago")
        elif kind == "level":
            words.append("episode level" if a[1] == 0 else f"level of {a[1] + 1} pilots")
        else:
            words.append({"run": "outage run", "acks": "past ACK/NACKs",
                          "past": "the whole past", "now": "current g (genie)"}[kind])
    return ", ".join(words) or "nothing"


_ORDER = ("now", "past", "pilots", "phase", "jump", "level", "run", "acks")


def config_information(cfg: ScenarioConfig, recurrent: bool = False) -> Information:
    """What a learner observes under ``cfg``'s observation settings; a recurrent policy keeps
    the whole past of what it observes (every pilot and, through the run length, ACK)."""
    if recurrent:
        return information(("past",))
    atoms: list[Atom] = [("pilots", 1 + int(cfg.obs_history))]
    if cfg.obs_change_flag:
        atoms.append(("phase", 1))
    if cfg.obs_change_periods:
        atoms.append(("phase", int(cfg.obs_change_periods)))
    if cfg.obs_level:
        atoms.append(("level", 0))
    if cfg.obs_run_length:
        atoms.append(("run",))
    if cfg.obs_history_outages:
        atoms.append(("acks",) if cfg.obs_history >= cfg.episode_slots else ("run",))
    return information(*_simplest(atoms))


def _simplest(atoms: Iterable[Atom]) -> list[Atom]:
    """Drop a phase atom that a longer one implies (the flag beside the phase over 3 periods)."""
    out = list(dict.fromkeys(atoms))
    longest = max((a[1] for a in out if a[0] == "phase"), default=0)
    return [a for a in out if a[0] != "phase" or a[1] == longest]


#: What each parameter-free reading of a reference sees (causal-ctx's depends on its setting).
_READS: dict[str, tuple[Atom, ...]] = {
    "mr": (), "ra": (), "const": (),
    "genie": (("now",),),
    "fbl-la": (("pilots", 1),),
    "causal": (("pilots", 1),),
    "olla": (("pilots", 1), ("acks",)),
    "causal-h": (("pilots", 1), ("phase", 1)),
}


def reference_information(name: str, params: dict | None = None) -> Information:
    """What reference ``name`` (with ``params``) reads."""
    if name in _READS:
        return information(*_READS[name])
    if name == "causal-ctx":
        from ._context import context_setting

        c = context_setting(params or {})
        atoms: list[Atom] = [("pilots", 1)]
        if c.phase_periods:
            atoms.append(("phase", c.phase_periods))
        if c.jump_bins:
            atoms.append(("jump",))
        if c.level_bins:
            atoms.append(("level", c.level_window))
        return information(*atoms)
    raise ValueError(f"unknown policy '{name}'")
