"""The evidence plan behind docs/results.md: which studies to train, in one resumable command.

``linkadapt evidence --part K/N`` runs the K-th of N interleaved shares of the plan (start N
processes to use N cores); every study resumes, so the command can be repeated after an
interruption. All studies share the study seed 0, hence the same 1000 × 500 unseen test slots,
on which ``linkadapt results`` then evaluates the references too (common random numbers).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from fnmatch import fnmatch

from linkadapt.envs import SCENARIOS, formulation, scenario_config
from linkadapt.study.core import LinkadaptError
from linkadapt.study.run import StudyConfig, run_study

ALIGNED_W1 = (0.35, 0.45, 0.6)
#: The ω1 at which SAC and TD3 are trained with 3 seeds (their best single-seed point in a
#: first pass over ALIGNED_W1), and further points below it for the two of them.
SEED_W1 = 0.35
SEEDED = ("sac", "td3")
EXTRA_W1 = (0.25, 0.3)
PLANNED_LEARNERS = ("sac", "td3", "ddpg", "ppo", "a2c", "ql")
#: Ablation of the aligned formulation on SAC at ω1 = SEED_W1: one ingredient undone each.
ABLATIONS: dict[str, dict[str, object]] = {
    "no-outage-charge": {"reward": "paper"},
    "paper-energy": {"energy_reward": "paper"},
    "linear-power": {"power_scale": "linear"},
    "sinr-obs": {"obs_signal": "sinr"},
    "2d-action": {"blocklength": "action"},
}


#: The scenario plan (issue "where does learning pay?"): one study per (learner, scenario,
#: training seed), every seed of a scenario on that scenario's common test slots (study seed 0,
#: ``agent_seed`` 0, 1, ...). SB3 learners train one ω1-conditioned agent per seed (its front);
#: QL, which has no conditioned mode, trains per trial over sampled ω1. Three phases, most
#: important first: SAC and DDPG with 5 seeds on the paper's channel and on ar1 at 100 Hz; TD3,
#: PPO, A2C and QL with 3 seeds there; DDPG with 5 seeds on the other four, where SAC trains as
#: its adopted twin ``sac-sbx-100k`` (``slots_plan``): SBX at 100,000 slots learnt as well as
#: torch SAC at 200,000 on both phase-1 scenarios (docs/scenarios.md's backend and budget
#: checks), at about a fifth of the cost. Within a phase the seed loop is outermost, so an
#: interrupted plan holds n seeds of each of its scenarios rather than all seeds of one.
SCENARIO_LEARNERS = ("sac", "ddpg")
#: Phase 3's learners: SAC's place there is taken by ``sac-sbx-100k``.
LATER_LEARNERS = ("ddpg",)
SCENARIO_ORDER = ("block", "ar1-100", "block-5", "ar1-500", "half-busy", "strong-inr")
SCENARIO_SEEDS = 5
OTHER_LEARNERS = ("td3", "ppo", "a2c", "ql")
OTHER_SEEDS = 3
#: QL's training episodes in the scenario plan: 200 × 500 = 100,000 slots a trial.
QL_TRAIN_EPISODES = 200
#: (learners, scenarios, seeds) of each phase, in order.
SCENARIO_PHASES = ((SCENARIO_LEARNERS, SCENARIO_ORDER[:2], SCENARIO_SEEDS),
                   (OTHER_LEARNERS, SCENARIO_ORDER[:2], OTHER_SEEDS),
                   (LATER_LEARNERS, SCENARIO_ORDER[2:], SCENARIO_SEEDS))
#: Trials of a conditioned study: ω1 points at which the one agent is evaluated (its front).
SCENARIO_TRIALS = 20
#: ``--plan backends`` (issue "a third of today's cost"): the SBX twins of phase 1, whose
#: intervals decide whether the JAX backend learns as well as the torch one.
BACKEND_LEARNERS = ("sac", "ddpg")
#: ``--plan history`` (issue "learners that use history"): learners with memory on the
#: scenarios where it should pay — SAC on the last 11 pilots (one period of 10 and one more,
#: the information ``causal-h`` uses), RecurrentPPO on the plain observation, and SAC (on SBX,
#: the cheaper backend) given causal-h's context bit itself, beside 10 pilots or alone: a net
#: reads an exact repeat of a pilot badly from raw dB values, the flag states it.
HISTORY_SCENARIOS = ("block", "ar1-500")
#: label -> (algorithm, scenario settings, study settings)
HISTORY_LEARNERS: dict[str, tuple[str, dict[str, object], dict[str, object]]] = {
    "sac-h11": ("sac", {"obs_history": 11}, {}),
    "ppo-lstm": ("ppo-lstm", {}, {}),
    "sac-sbx-h10f": ("sac", {"obs_history": 10, "obs_change_flag": True}, {"backend": "sbx"}),
    "sac-sbx-flag": ("sac", {"obs_change_flag": True}, {"backend": "sbx"}),
    # h10f trained over log-uniform ω1 and seeing log ω1: its 5 linear seeds spread
    # 0.0225–0.0468 on block, the worst where the edge sat at the thin end of its ω1 input
    "sac-sbx-log-h10f": ("sac", {"obs_history": 10, "obs_change_flag": True},
                         {"backend": "sbx", "w1_scale": "log"}),
    # causal-ctx's information: h10f, the share of changes at this phase over 3 periods and
    # the episode's running level; at the adopted twin's budget (SBX, 100,000 slots)
    "sac-sbx-ctx": ("sac", {"obs_history": 10, "obs_change_flag": True,
                            "obs_change_periods": 3, "obs_level": True},
                    {"backend": "sbx", "w1_scale": "log", "shared_episodes": 200}),
}
#: The block-fading scenarios, where the pilot's phase structure can pay (docs/model.md §3.2).
BLOCK_FADING = ("block", "block-5", "half-busy", "strong-inr")
#: Learners set against ``causal-ctx`` of their information on ``BLOCK_FADING``: the learner
#: with its features, and RecurrentPPO (all of the past) on the three beyond block.
CONTEXT_LEARNERS = ("sac-sbx-ctx",)
#: The history learner that came closest to its targets, also on the suite's other scenarios:
#: issue 19 asks that it show no loss against its memoryless version on any of them.
HISTORY_SUITE_LEARNERS = ("sac-sbx-log-h10f",)
#: Issue 19's no-loss check: each learner with history -> its memoryless versions, most alike
#: first (the same learner on the plain observation); on each scenario it is checked against
#: the first one trained there. The later ones are adopted twins of the first
#: (``CHEAPER_TWINS``), standing in where only they train: ``sac-sbx-100k`` on the four
#: scenarios beyond block and ar1-100. ``sac-sbx-log-h10f`` also differs from ``sac-sbx`` in
#: its ω1 scale (log), which tied the linear one on block.
MEMORYLESS_VERSIONS: dict[str, tuple[str, ...]] = {
    "sac-h11": ("sac", "sac-sbx", "sac-sbx-100k"), "ppo-lstm": ("ppo",),
    "sac-sbx-ctx": ("sac-sbx-100k",),
    **{label: ("sac-sbx", "sac-sbx-100k")
       for label in ("sac-sbx-h10f", "sac-sbx-flag", "sac-sbx-log-h10f")}}
#: ``--plan budget`` (issue 19): PPO and A2C per trial at 200,000 slots, the formulation plan's
#: ω1 points, to tell the 4x budget from ω1-conditioning (docs/results.md).
BUDGET_LEARNERS = ("a2c", "ppo")
BUDGET_TRAIN_EPISODES = 400
#: ``--plan slots`` (issue "a third of today's cost", item 2): SAC on SBX, the cheapest learner
#: that learns as well, on fewer training slots than the conditioned agent's 200,000, on phase
#: 1's scenarios and seeds: label -> (the twin it is checked against, training episodes of 500
#: slots, ``--hyperparams``). ``sac-sbx-100k`` against ``sac-sbx`` says whether the suite's
#: budget can halve; both its checks passed, so it then trains SAC's 5 seeds on the suite's
#: other four scenarios (``SLOTS_SUITE_LEARNER``, phase 3 of the scenario plan). Against it,
#: ``sac-sbx-50k`` asks whether the budget halves again, and ``sac-sbx-50k-utd2`` whether two
#: updates a slot (the same updates, so about the same cost) reach its front in half the slots.
SLOTS_LEARNERS: dict[str, tuple[str, int, tuple[str, ...]]] = {
    "sac-sbx-100k": ("sac-sbx", 200, ()),
    "sac-sbx-50k": ("sac-sbx-100k", 100, ()),
    "sac-sbx-50k-utd2": ("sac-sbx-100k", 100, ("gradient_steps=2",)),
}
SLOTS_SUITE_LEARNER = "sac-sbx-100k"
PLANS = ("formulation", "scenarios", "backends", "history", "budget", "slots")
#: A cheaper twin -> (the learner it stands in for, what differs, how docs/scenarios.md names
#: it): the doc places the twin's IQM against that learner's interval on every scenario both
#: have, and projects the plan's cost with each learner at its cheapest measured twin.
CHEAPER_TWINS: dict[str, tuple[str, str, str]] = {
    "sac-sbx": ("sac", "Backend", "SBX"), "ddpg-sbx": ("ddpg", "Backend", "SBX"),
    **{label: (base, "Budget", f"{episodes * 500:,} slots" + "".join(
        f" at {v} updates a slot" for k, _, v in (h.partition("=") for h in hp)
        if k == "gradient_steps"))
       for label, (base, episodes, hp) in SLOTS_LEARNERS.items()}}


@dataclass(frozen=True)
class PlannedStudy:
    label: str  # the group it reports under in docs/results.md
    config: StudyConfig


def plan(storage: str, results: str) -> list[PlannedStudy]:
    """Every study of the evidence, most important first."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0)
    aligned = formulation("aligned")
    out: list[PlannedStudy] = []
    for algo in PLANNED_LEARNERS:
        for w1 in ALIGNED_W1:
            trials = 3 if (algo in SEEDED and w1 == SEED_W1) else 1
            scen = aligned.replace(ql_bins=41) if algo == "ql" else aligned
            out.append(PlannedStudy(f"{algo}/aligned", dataclasses.replace(
                base, algo=algo, preset="aligned", space="aligned", w1=w1, trials=trials,
                scenario=scen, study=f"{algo}-aligned-w1={w1:g}")))
    for algo in SEEDED:
        for w1 in EXTRA_W1:
            out.append(PlannedStudy(f"{algo}/aligned", dataclasses.replace(
                base, algo=algo, preset="aligned", space="aligned", w1=w1, trials=1,
                scenario=aligned, study=f"{algo}-aligned-w1={w1:g}")))
    for algo in PLANNED_LEARNERS:
        out.append(PlannedStudy(f"{algo}/paper", dataclasses.replace(
            base, algo=algo, preset="paper", space="paper", w1=0.3, trials=1,
            study=f"{algo}-paper-w1=0.3")))
    for name, change in ABLATIONS.items():
        out.append(PlannedStudy(f"ablation/{name}", dataclasses.replace(
            base, algo="sac", preset="aligned", space="aligned", w1=SEED_W1, trials=1,
            scenario=aligned.replace(**change), study=f"sac-ablation-{name}-w1={SEED_W1:g}")))
    return out


def scenario_study_name(algo: str, scenario: str, agent_seed: int) -> str:
    mode = "trial" if algo == "ql" else "cond"  # QL trains per trial (no conditioned mode)
    return f"{algo}-{mode}-{scenario}-s{agent_seed}"


def scenario_plan(storage: str, results: str) -> list[PlannedStudy]:
    """The scenario plan's studies, phase by phase, seeds outermost (``SCENARIO_PHASES``)."""
    assert set(SCENARIO_ORDER) == set(SCENARIOS), "every scenario of the suite is planned"
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0,
                       preset="aligned", space="aligned", agent="conditioned",
                       trials=SCENARIO_TRIALS)
    aligned = formulation("aligned")
    out = []
    for learners, scenarios, seeds in SCENARIO_PHASES:
        for i in range(seeds):
            for scen in scenarios:
                for algo in learners:
                    cfg = dataclasses.replace(base, algo=algo, agent_seed=i,
                                              scenario=scenario_config(scen, aligned),
                                              study=scenario_study_name(algo, scen, i))
                    if algo == "ql":  # 41 grid points per dimension, as docs/results.md's QL;
                        # 100,000 slots a trial, the budget issue 19 sets the fair QL
                        cfg = dataclasses.replace(cfg, agent="per-trial",
                                                  train_episodes=QL_TRAIN_EPISODES,
                                                  scenario=cfg.scenario.replace(ql_bins=41))
                    out.append(PlannedStudy(f"{algo}/{scen}", cfg))
    return out


def _seed_study(label: str, algo: str, scen: str, i: int, base: StudyConfig,
                extra: dict[str, object] | None = None, **kw: object) -> PlannedStudy:
    cfg = dataclasses.replace(base, algo=algo, agent_seed=i, study=f"{label}-cond-{scen}-s{i}",
                              scenario=scenario_config(scen, formulation("aligned")).replace(
                                  **(extra or {})), **kw)
    return PlannedStudy(f"{label}/{scen}", cfg)


def backends_plan(storage: str, results: str) -> list[PlannedStudy]:
    """SAC and DDPG on SBX with phase 1's seeds, scenarios and settings (``sac-sbx``, ...)."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0,
                       preset="aligned", space="aligned", agent="conditioned",
                       trials=SCENARIO_TRIALS)
    return [_seed_study(f"{algo}-sbx", algo, scen, i, base, backend="sbx")
            for i in range(SCENARIO_SEEDS) for scen in SCENARIO_ORDER[:2]
            for algo in BACKEND_LEARNERS]


def history_plan(storage: str, results: str) -> list[PlannedStudy]:
    """The learners with memory (``HISTORY_LEARNERS``) on ``HISTORY_SCENARIOS``, 5 seeds;
    then ``HISTORY_SUITE_LEARNERS`` on the suite's other scenarios, 5 seeds (seeds outermost
    within each part)."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0,
                       preset="aligned", space="aligned", agent="conditioned",
                       trials=SCENARIO_TRIALS)
    others = tuple(s for s in SCENARIO_ORDER if s not in HISTORY_SCENARIOS)
    first = tuple(x for x in HISTORY_LEARNERS if x not in CONTEXT_LEARNERS)
    parts = ((HISTORY_SCENARIOS, first), (others, HISTORY_SUITE_LEARNERS),
             (BLOCK_FADING, CONTEXT_LEARNERS),
             (tuple(s for s in BLOCK_FADING if s not in HISTORY_SCENARIOS), ("ppo-lstm",)))

    def study(label: str, scen: str, i: int) -> PlannedStudy:
        algo, extra, kw = HISTORY_LEARNERS[label]
        return _seed_study(label, algo, scen, i, base, extra, **kw)

    return _seeds_outermost(parts, study)


def _seeds_outermost(parts: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...],
                     study: Callable[[str, str, int], PlannedStudy]) -> list[PlannedStudy]:
    """``study(label, scenario, seed)`` for each part (scenarios, labels) in turn, seeds
    outermost within a part: an interrupted part holds n seeds of each of its scenarios."""
    return [study(label, scen, i) for scenarios, labels in parts
            for i in range(SCENARIO_SEEDS) for scen in scenarios for label in labels]


def slots_plan(storage: str, results: str) -> list[PlannedStudy]:
    """SAC (SBX) conditioned at fewer training slots (``SLOTS_LEARNERS``): 5 seeds of
    ``sac-sbx-100k`` on block and ar1-100 (its budget check), then on the other four scenarios
    (SAC's phase 3), then 5 seeds of the other slots learners on block and ar1-100; seeds
    outermost within each part."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0,
                       preset="aligned", space="aligned", agent="conditioned",
                       trials=SCENARIO_TRIALS, backend="sbx")
    rest = tuple(x for x in SLOTS_LEARNERS if x != SLOTS_SUITE_LEARNER)
    parts = ((SCENARIO_ORDER[:2], (SLOTS_SUITE_LEARNER,)),
             (SCENARIO_ORDER[2:], (SLOTS_SUITE_LEARNER,)), (SCENARIO_ORDER[:2], rest))

    def study(label: str, scen: str, i: int) -> PlannedStudy:
        _, episodes, hp = SLOTS_LEARNERS[label]
        return _seed_study(label, "sac", scen, i, base, shared_episodes=episodes,
                           hyperparams=hp)

    return _seeds_outermost(parts, study)


def budget_plan(storage: str, results: str) -> list[PlannedStudy]:
    """PPO and A2C per trial at 200,000 slots, one trial at each of ``ALIGNED_W1``."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0,
                       preset="aligned", space="aligned", trials=1,
                       train_episodes=BUDGET_TRAIN_EPISODES, scenario=formulation("aligned"))
    return [PlannedStudy(f"{algo}/aligned-200k", dataclasses.replace(
        base, algo=algo, w1=w1, study=f"{algo}-aligned-w1={w1:g}-200k"))
        for algo in BUDGET_LEARNERS for w1 in ALIGNED_W1]


def seed_plans(storage: str, results: str) -> list[PlannedStudy]:
    """Every per-scenario seed study of docs/scenarios.md: the scenario plan, then the
    backend, history and slots plans (their labels name their learners: ``sac-sbx``,
    ``sac-h11``, ``sac-sbx-100k``)."""
    return [*scenario_plan(storage, results), *backends_plan(storage, results),
            *history_plan(storage, results), *slots_plan(storage, results)]


def parse_part(text: str) -> tuple[int, int]:
    k, sep, n = text.partition("/")
    if not sep or not k.isdigit() or not n.isdigit() or not 1 <= int(k) <= int(n):
        raise LinkadaptError(f"--part expects K/N with 1 <= K <= N, got '{text}'")
    return int(k), int(n)


def _matches(p: PlannedStudy, pattern: str) -> bool:
    return fnmatch(p.config.study, pattern) or fnmatch(p.label, pattern)


def select(studies: list[PlannedStudy], only: tuple[str, ...] = ()) -> list[PlannedStudy]:
    """The studies whose name or label matches one of the shell patterns ``only`` (all when
    empty): ``sac-sbx-h10f-*`` or ``*/block``. A pattern that matches nothing is an error, so a
    typo never runs an empty plan as if it were complete."""
    if not only or not studies:
        return studies
    for pat in only:
        if not any(_matches(p, pat) for p in studies):
            raise LinkadaptError(f"--only '{pat}' matches no study of this plan "
                                 f"(names look like '{studies[0].config.study}', "
                                 f"labels like '{studies[0].label}')")
    return [p for p in studies if any(_matches(p, pat) for pat in only)]


def plan_studies(storage: str, results: str, which: str = "formulation",
                 only: tuple[str, ...] = (), part: str = "1/1") -> list[PlannedStudy]:
    """The studies of plan ``which`` (see :data:`PLANS`) matching ``only``, and of them the
    K-th of N interleaved shares (``part`` "K/N")."""
    k, n = parse_part(part)
    if which not in PLANS:
        raise LinkadaptError(f"unknown plan '{which}' (choose from {', '.join(PLANS)})")
    studies = select({"formulation": plan, "scenarios": scenario_plan,
                      "backends": backends_plan, "history": history_plan,
                      "budget": budget_plan, "slots": slots_plan}[which](storage, results), only)
    return [p for i, p in enumerate(studies) if i % n == k - 1]


#: What a stored study must share with its planned config to count as that study (its test
#: slots and its learner); metadata written before a key existed holds that key's default.
#: The budgets (training and test episodes) are left out: a smaller run of the plan's setup
#: (a test's, a trial run's) still reads as its study.
_SETUP_KEYS = {"algo": None, "agent": None, "agent_seed": 0, "seed": None, "scenario": None,
               "backend": "sb3", "w1_scale": "linear", "hyperparams": {}}


def has_plan_setup(meta: dict[str, object], config: StudyConfig) -> bool:
    """Whether a stored study's metadata ``meta`` is the setup the plan gives ``config``."""
    want = config.metadata()
    return all(meta.get(k, default) == want[k] for k, default in _SETUP_KEYS.items())


@dataclass(frozen=True)
class PlanProgress:
    """What the storage holds of one planned study (``linkadapt evidence --list``)."""

    study: str
    label: str
    target: int  # trials the plan asks for
    complete: int = 0
    feasible: int = 0
    failed: int = 0
    planned_setup: bool = True  # False: a study of that name with another setup (not the plan's)


def plan_progress(storage: str, studies: list[PlannedStudy]) -> list[PlanProgress]:
    """Per planned study, what ``storage`` holds of it; a study (or an SQLite or journal file)
    not there yet holds nothing. Reads only: nothing is created or trained."""
    from linkadapt.study.storage import count_states, open_studies, storage_file

    file = storage_file(storage)
    opened = {} if file is not None and not file.is_file() else {
        ls.name: ls for ls in open_studies(storage, [p.config.study for p in studies],
                                           missing_ok=True)}
    out = []
    for p in studies:
        ls = opened.get(p.config.study)
        if ls is None:
            out.append(PlanProgress(p.config.study, p.label, p.config.target))
            continue
        c = count_states(ls.study)
        out.append(PlanProgress(p.config.study, p.label, p.config.target, c["complete"],
                                c["feasible"], c["fail"], has_plan_setup(ls.meta, p.config)))
    return out


def progress_lines(rows: list[PlanProgress]) -> list[str]:
    """``evidence --list``'s text: one line per study, then the count done."""
    width = max((len(r.study) for r in rows), default=0)
    lwidth = max((len(r.label) for r in rows), default=0)
    lines = []
    for r in rows:
        state = ("not the plan's setup: rename it" if not r.planned_setup else
                 "done" if r.complete >= r.target else "partial" if r.complete else "to run")
        failed = f", {r.failed} failed" if r.failed else ""
        lines.append(f"{r.study:<{width}}  {r.label:<{lwidth}}  {r.complete}/{r.target} "
                     f"complete, {r.feasible} feasible{failed}  [{state}]")
    done = sum(r.planned_setup and r.complete >= r.target for r in rows)
    lines.append(f"{done} of {len(rows)} studies done")
    return lines


def run_evidence(storage: str, results: str, part: str = "1/1",
                 which: str = "formulation", only: tuple[str, ...] = (),
                 progress: Callable[[int, int, str], None] | None = None) -> list[str]:
    """Run (or resume) this process's share of a plan; return the studies it ran.

    ``which``: ``formulation`` (docs/results.md's learners and ablations), ``scenarios``
    (:func:`scenario_plan`), ``backends`` (:func:`backends_plan`), ``history``
    (:func:`history_plan`), ``budget`` (:func:`budget_plan`) or ``slots``
    (:func:`slots_plan`). ``only``: shell patterns on study names or labels (:func:`select`);
    the shares of ``part`` split what they select. ``progress(k, n, what)`` is told before
    each of the n studies that still have trials to run (the ones done are only checked), so
    an ETA counts real work.
    """
    share = plan_studies(storage, results, which, only, part)
    left = {r.study for r in plan_progress(storage, share)
            if not (r.planned_setup and r.complete >= r.target)}
    todo = [p for p in share if p.config.study in left]
    done = []
    for i, p in enumerate(share, 1):
        if progress is not None and p in todo:
            k = todo.index(p)
            progress(k, len(todo), f"{p.config.study}: training and testing "
                                   f"({k} of {len(todo)} studies left to run done)")
        res = run_study(p.config)
        c = res.counts
        print(f"[{i}/{len(share)}] {res.name}: {c['complete']}/{p.config.target} complete, "
              f"{c['feasible']} feasible", flush=True)
        if res.interrupted:
            raise KeyboardInterrupt
        done.append(res.name)
    return done
