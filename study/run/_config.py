"""``StudyConfig``: one ``linkadapt run``, and the settings a resume must match."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from linkadapt.envs import (
    DEFAULT_SCENARIO,
    W1_SCALES,
    ScenarioConfig,
    formulation_of,
    scenario_of,
)
from linkadapt.study.agents import SPACES, get_algo, parse_hyperparams
from linkadapt.study.core import LinkadaptError, __version__, has_control
from linkadapt.study.storage import DEFAULT_STORAGE, StudyMeta, check_heartbeat, check_url

from ._presets import Preset, get_preset
from ._pruning import PRUNERS
from ._sampling import SAMPLERS

#: ``--agent``: how a study's learners are trained.
AGENTS = ("per-trial", "conditioned")


def _opt(default: Any, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"doc": doc, **kw})


@dataclass(frozen=True)
class StudyConfig:
    """One ``linkadapt run``: which algorithm, where its trials are stored, and their budget."""

    algo: str = _opt("sac", "algorithm (learner or reference)")
    study: str | None = _opt(
        None, "study name (default: ALGO-PRESET[-SCENARIO][-w1=X][-sAGENT_SEED])")
    storage: str = _opt(DEFAULT_STORAGE, "Optuna storage URL, or a path ending in .log")
    trials: int | None = _opt(None, "total number of complete trials (default: the preset's)")
    preset: str = _opt("quick", "budget preset: quick, paper or aligned")
    train_episodes: int | None = _opt(None, "override the preset's training episodes "
                                      "(default: the preset's)")
    test_episodes: int | None = _opt(None, "override the preset's test episodes "
                                     "(default: the preset's)")
    jobs: int = _opt(1, "worker processes on this machine (joblib)")
    sampler: str = _opt("random", "outer-loop sampler: " + ", ".join(SAMPLERS))
    space: str = _opt(
        "paper", "hyperparameters: paper (Table I), tune (sampled) or aligned (docs/model.md)"
    )
    hyperparams: tuple[str, ...] = _opt(
        (), "KEY=VALUE: set one hyperparameter on top of --space, for every trial (repeat "
        "the flag; values are Python literals: 5e-4, 128, [64, 64], True; default: none)")
    seed: int = _opt(0, "study seed: ω1 sequence, training and test seeds derive from it")
    agent_seed: int = _opt(
        0, "training-seed index: studies that differ only in it share their ω1 sequence and "
        "test slots, and train their agents on independent seeds (seed statistics)")
    w1: float | None = _opt(None, "fix ω1 for every trial (0 < w1 < 1) instead of sampling it "
                                  "(default: sampled)")
    results: str = _opt("results", "artifact root; trials go to RESULTS/STUDY/trial-N/")
    heartbeat_interval: int = _opt(10, "seconds between a worker's heartbeats (RDB storages)")
    grace_period: int = _opt(30, "seconds without heartbeat before a trial is failed")
    max_failures: int = _opt(5, "consecutive failed trials after which a worker gives up")
    agent: str = _opt(
        "per-trial", "per-trial: every trial trains its own agent from scratch (the paper); "
        "conditioned: one ω1-conditioned agent per study, trained once, that each trial "
        "evaluates at its ω1 (SB3 learners; docs/model.md §6)")
    shared_episodes: int | None = _opt(
        None, "training episodes of the conditioned agent (default: 4 × the preset's "
        "training episodes)")
    w1_scale: str = _opt(
        "linear", "how the conditioned agent trains over ω1 and sees it: linear (ω1 uniform, "
        "observed linearly) or log (ω1 log-uniform, observed as log ω1: more of its training "
        "and of its input near a small-ω1 feasibility edge; default: linear)")
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig, metadata={"doc": "scenario"})
    device: str = _opt(
        "cpu", "torch device SB3 learners train on: cpu, cuda, cuda:N or auto (the test phase "
        "always runs on the CPU; default: cpu)")
    backend: str = _opt(
        "sb3", "who implements the learner: sb3 (stable-baselines3, torch; the reference) or "
        "sbx (SBX, JAX; sac, td3 and ddpg; pip install 'linkadapt[jax]'; default: sb3)")
    timeout: float | None = _opt(
        None, "seconds after which a worker starts no new trial (those in flight finish; the "
        "same command resumes; default: none)")
    eval_freq: int = _opt(
        0, "training steps between validation runs of an SB3 trial's policy on fixed "
        "validation episodes (never test ones): evaluations.csv and best_model.zip in its "
        "folder, as SB3's EvalCallback; the trial is still tested on its final model "
        "(default: 0, none)")
    eval_episodes: int = _opt(10, "validation episodes of each --eval-freq run")
    pruner: str = _opt(
        "none", "none, or median: stop a trial at a validation run (--eval-freq) where more "
        "than half of the completed trials validated there dominate it (f1, energy, "
        "feasibility); a pruned trial is never feasible and does not count toward --trials "
        "(default: none)")
    pruner_startup: int = _opt(
        5, "completed trials validated at a step before the median pruner prunes there "
        "(Optuna's n_startup_trials)")
    tensorboard: str | None = _opt(
        None, "folder for SB3's TensorBoard logs of every trial (optional: pip install "
        "tensorboard; default: none)")
    progress: bool = field(default=True, metadata={"doc": "show a progress bar"})

    def resolved_preset(self) -> Preset:
        return get_preset(self.preset).with_overrides(
            train_episodes=self.train_episodes, test_episodes=self.test_episodes
        )

    @property
    def target(self) -> int:
        return self.trials if self.trials is not None else self.resolved_preset().trials

    @property
    def study_name(self) -> str:
        if self.study:
            return self.study
        # the paper's channel keeps the plain name; another of the suite is named in it
        name = scenario_of(self.scenario)
        channel = f"-{name}" if name not in (None, DEFAULT_SCENARIO) else ""
        suffix = f"-w1={self.w1:g}" if self.w1 is not None else ""
        seed = f"-s{self.agent_seed}" if self.agent_seed else ""
        return f"{self.algo}-{self.preset}{channel}{suffix}{seed}"

    @property
    def shared_train_episodes(self) -> int:
        """Training episodes of the shared agent under ``agent='conditioned'``."""
        if self.shared_episodes is not None:
            return self.shared_episodes
        return 4 * self.resolved_preset().train_episodes

    def resolved_device(self) -> str:
        """``device`` with ``auto`` resolved (cuda when torch sees one, else cpu)."""
        if self.device != "auto":
            return self.device
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"

    def _check_device(self) -> None:
        d = self.device
        if d in ("cpu", "auto"):
            return
        if not (d == "cuda" or (d.startswith("cuda:") and d[5:].isdigit())):
            raise LinkadaptError(f"unknown --device '{d}' (choose cpu, cuda, cuda:N or auto)")
        if get_algo(self.algo).kind != "sb3":
            raise LinkadaptError(f"--device applies to SB3 learners; '{self.algo}' has no torch "
                                 "model")
        import torch

        if not torch.cuda.is_available():
            raise LinkadaptError(f"--device {d}: torch {torch.__version__} sees no CUDA device "
                                 "here; use --device cpu (or auto)")
        if ":" in d and int(d[5:]) >= torch.cuda.device_count():
            raise LinkadaptError(f"--device {d}: only {torch.cuda.device_count()} CUDA "
                                 "device(s) here")

    def _check_backend(self) -> None:
        from linkadapt.study.agents import BACKENDS, SBX_LEARNERS

        if self.backend not in BACKENDS:
            raise LinkadaptError(f"unknown --backend '{self.backend}' (choose from "
                                 f"{', '.join(BACKENDS)})")
        if self.backend == "sb3":
            return
        if self.algo not in SBX_LEARNERS:
            raise LinkadaptError(f"--backend sbx implements {', '.join(SBX_LEARNERS)}, not "
                                 f"'{self.algo}'")
        if self.device != "cpu":
            raise LinkadaptError("--device applies to the torch backend; SBX (JAX) runs on "
                                 "the CPU here")
        import importlib.util

        if importlib.util.find_spec("sbx") is None:
            raise LinkadaptError("--backend sbx needs SBX (JAX): pip install 'linkadapt[jax]'")

    def backend_hp(self) -> dict[str, Any]:
        """What a trial's hyperparameters carry of the backend: nothing for the default (the
        stored form of every study before backends), ``backend: sbx`` otherwise."""
        return {} if self.backend == "sb3" else {"backend": self.backend}

    def hp_overrides(self) -> dict[str, Any]:
        """``--hyperparams`` as a dict (checked against the algorithm's hyperparameters)."""
        return parse_hyperparams(get_algo(self.algo), list(self.hyperparams))

    def validate(self) -> None:
        spec = get_algo(self.algo)
        check_url(self.storage)  # before anything is written (a typo once made ./results/)
        self.resolved_preset()
        if self.sampler not in SAMPLERS:
            raise LinkadaptError(
                f"unknown sampler '{self.sampler}' (choose from {', '.join(SAMPLERS)})"
            )
        if self.space not in SPACES:
            raise LinkadaptError(
                f"unknown space '{self.space}' (choose from {', '.join(SPACES)})"
            )
        self.hp_overrides()  # an unknown name or a malformed item is refused here
        self._check_device()
        self._check_backend()
        if self.w1_scale not in W1_SCALES:
            raise LinkadaptError(f"unknown --w1-scale '{self.w1_scale}' (choose from "
                                 f"{', '.join(W1_SCALES)})")
        if self.w1_scale != "linear" and self.agent != "conditioned":
            raise LinkadaptError("--w1-scale applies to --agent conditioned (a per-trial "
                                 "agent trains at its trial's ω1 alone)")
        if self.timeout is not None and not self.timeout > 0:
            raise LinkadaptError(f"--timeout must be > 0 seconds, got {self.timeout:g}")
        if self.eval_freq < 0 or self.eval_episodes < 1:
            raise LinkadaptError("--eval-freq must be >= 0 and --eval-episodes >= 1")
        if self.eval_freq and (spec.kind != "sb3" or self.agent != "per-trial"):
            raise LinkadaptError("--eval-freq applies to SB3 learners trained per trial "
                                 f"(not '{self.algo}' with --agent {self.agent})")
        if self.pruner not in PRUNERS:
            raise LinkadaptError(
                f"unknown pruner '{self.pruner}' (choose from {', '.join(PRUNERS)})")
        if self.pruner != "none" and not self.eval_freq:
            raise LinkadaptError(f"--pruner {self.pruner} prunes at validation runs: give "
                                 "--eval-freq STEPS too")
        if self.pruner_startup < 1:
            raise LinkadaptError(f"--pruner-startup must be >= 1, got {self.pruner_startup}")
        if self.w1 is not None:
            if not 0.0 < self.w1 < 1.0:
                raise LinkadaptError(f"--w1 must lie in (0, 1), got {self.w1:g}")
            if spec.kind == "reference":
                raise LinkadaptError(f"--w1 applies to learners; '{self.algo}' has no ω1")
        if self.agent not in AGENTS:
            raise LinkadaptError(
                f"unknown agent mode '{self.agent}' (choose from {', '.join(AGENTS)})")
        if self.agent == "conditioned":
            if spec.kind != "sb3":
                raise LinkadaptError(
                    f"--agent conditioned needs an SB3 learner, not '{self.algo}' ({spec.kind})")
            if self.space == "tune":
                raise LinkadaptError("--agent conditioned shares one agent, so its "
                                     "hyperparameters cannot be sampled: use --space paper "
                                     "or aligned")
            if self.w1 is not None:
                raise LinkadaptError("--agent conditioned evaluates one agent at every "
                                     "trial's sampled ω1: drop --w1")
        if self.shared_episodes is not None and (
                self.shared_episodes < 1 or self.agent != "conditioned"):
            raise LinkadaptError("--shared-episodes must be >= 1, with --agent conditioned")
        if self.trials is not None and self.trials < 1:
            raise LinkadaptError("--trials must be >= 1")
        if self.jobs < 1:
            raise LinkadaptError("--jobs must be >= 1")
        if not 0 <= self.agent_seed < 2**31:
            raise LinkadaptError(f"--agent-seed must lie in [0, 2**31), got {self.agent_seed}")
        if not 0 <= self.seed < 2**63:  # numpy's SeedSequence takes no negative entropy
            raise LinkadaptError(f"--seed must lie in [0, 2**63), got {self.seed}")
        if self.max_failures < 1:
            raise LinkadaptError(f"--max-failures must be >= 1 (failed trials in a row before "
                                 f"a worker gives up), got {self.max_failures}")
        if self.study is not None and not self.study.strip():
            raise LinkadaptError(f"--study {self.study!r}: a study needs a name (leave "
                                 "--study out for the default one)")
        check_heartbeat(self.heartbeat_interval, self.grace_period)
        check_study_name(self.study_name, self.results)
        if self.tensorboard is not None:
            import importlib.util

            if importlib.util.find_spec("tensorboard") is None:
                raise LinkadaptError(
                    "--tensorboard needs the tensorboard package: pip install tensorboard"
                )

    def metadata(self) -> StudyMeta:
        """What is stored with the study; resuming with a different value is refused."""
        spec = get_algo(self.algo)
        return {
            "algo": self.algo,
            "kind": spec.kind,
            "preset": self.resolved_preset().to_dict(),
            "space": self.space if spec.kind != "reference" else None,
            "hyperparams": self.hp_overrides(),
            "scenario": self.scenario.to_dict(),
            "scenario_name": scenario_of(self.scenario),
            "formulation": formulation_of(self.scenario),
            "fixed_w1": self.w1,
            "seed": self.seed,
            "agent_seed": self.agent_seed,
            "sweep_param": spec.sweep.name if spec.sweep else None,
            "sampler": self.sampler,
            "agent": self.agent,
            "shared_episodes": self.shared_train_episodes if self.agent == "conditioned"
            else None,
            "backend": self.backend,
            "w1_scale": self.w1_scale,
            "settings": self.resolved_settings(),
            "information": self.information(),
            "version": __version__,  # not locked: a resume under another one is told
        }

    def information(self) -> str:
        """What the study's policy observes, in words (``envs._information``): stored with
        the study and shown by ``judge``, REPORT.md and docs/scenarios.md."""
        from linkadapt.envs._information import (
            config_information,
            describe,
            reference_information,
        )

        if get_algo(self.algo).kind == "reference":
            return describe(reference_information(self.algo))
        return describe(config_information(self.scenario, recurrent=self.algo == "ppo-lstm"))

    def resolved_settings(self) -> dict[str, Any] | None:
        """The learner's hyperparameters as its trials will train with them (the space's
        values, then ``--hyperparams``), locked so that a change of a space's values in a
        later release cannot mix two learners in one study; None where they are sampled per
        trial (``--space tune``) or for a reference."""
        from linkadapt.study.agents import hyperparameters

        spec = get_algo(self.algo)
        if spec.kind == "reference" or self.space == "tune":
            return None
        hp = hyperparameters(spec, self.space, None, self.hp_overrides())
        if spec.kind == "sb3":
            hp.update(self.backend_hp())
        import json

        return json.loads(json.dumps(hp, default=str))  # as stored: tuples are lists


#: A study name is a folder name; file systems stop at 255 bytes, and the hidden names made
#: beside a study's folders (``.NAME.failed-XXXXXXXX``) need room.
MAX_STUDY_NAME_BYTES = 200


def check_study_name(name: str, results: str) -> None:
    """A study name maps to the folder RESULTS/NAME, which must stay inside RESULTS.

    ``.``, ``..``, separators and control characters are refused (``--study ..`` would
    otherwise write into, and replace trial folders of, another study).
    """
    if not name or name in (".", "..") or "/" in name or "\\" in name or has_control(name):
        raise LinkadaptError(
            f"invalid study name {name!r}: use letters, digits and -_.=, not '.', '..', "
            "separators or control characters"
        )
    if name.startswith("."):  # hidden names are the toolkit's own (.artifacts, partial folders)
        raise LinkadaptError(f"invalid study name {name!r}: it may not start with '.'")
    size = len(name.encode("utf-8", "surrogateescape"))
    if size > MAX_STUDY_NAME_BYTES:
        raise LinkadaptError(
            f"study name of {size} bytes is too long: at most {MAX_STUDY_NAME_BYTES} (it names "
            "the results folder, and file names stop at 255)")
    root = Path(results).resolve()
    if (root / name).resolve().parent != root:
        raise LinkadaptError(f"study name {name!r} leaves the results folder {root}")


#: Keys whose change would mix incomparable trials in one study.
#: The sampler is locked too: a resume with another sampler would silently change how the
#: remaining trials are drawn, and ``random`` promises trial n's parameters from (seed, n).
_LOCKED = ("algo", "preset", "space", "hyperparams", "scenario", "fixed_w1", "seed",
           "agent_seed", "sampler", "agent", "shared_episodes", "backend", "w1_scale",
           "settings")
#: Locked keys a study made before them may lack; such a study is not checked on them (its
#: resolved settings were never stored, so nothing says what they were).
_UNCHECKED_IF_ABSENT = ("sampler", "settings")
#: The value of a locked key in a study made before the key existed.
_BEFORE = {"agent": "per-trial", "shared_episodes": None, "agent_seed": 0, "hyperparams": {},
           "backend": "sb3", "w1_scale": "linear"}


def _said(v: Any) -> str:
    """A stored setting in a message: never Python's ``None``."""
    return "unset" if v is None else str(v)


def check_metadata(stored: dict[str, Any], wanted: dict[str, Any], name: str) -> None:
    diffs = []
    for key in _LOCKED:
        if key in _UNCHECKED_IF_ABSENT and key not in stored:
            continue
        a, b = stored.get(key, _BEFORE.get(key)), wanted.get(key)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            sub = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            pairs = (f"{k}: {_said(a.get(k))} -> {_said(b.get(k))}" for k in sub)
            diffs.append(f"{key} ({', '.join(pairs)})")
        else:
            diffs.append(f"{key} ({_said(a)} -> {_said(b)})")
    if diffs:
        raise LinkadaptError(
            f"study '{name}' exists with a different {'; '.join(diffs)}; "
            "resume with the original settings or choose another --study"
        )
