"""linkadapt.envs — the in-X subnetwork link scenario (docs/model.md §1–§3, §7).

Physics kernels are pure, vectorised numpy functions, one model per module; the Gymnasium
environment and the batched simulator call the same kernels.
"""

from gymnasium.envs.registration import register, registry

from . import _metrics as metrics
from ._batch import (
    TEST_STREAM,
    TRAIN_STREAM,
    VALIDATION_STREAM,
    SimResult,
    SlotArrays,
    draw_gains,
    episode_rng,
    episode_seeds,
    simulate,
    summarize,
    train_seed,
)
from ._causal import CausalTable, fit_causal
from ._channel import EpisodeChannel, draw_episode, draw_episodes
from ._conditioned import (
    W1_SCALES,
    ConditionedPolicy,
    OmegaConditioned,
    check_w1_scale,
    draw_w1,
    omega_feature,
)
from ._config import (
    FORMULATIONS,
    ConfigError,
    ScenarioConfig,
    field_docs,
    field_names,
    formulation,
    parse_overrides,
)
from ._diagnostics import obs_dependence_db, policy_diagnostics
from ._edge import EDGE_TOL_DB, Edge, feasibility_edge
from ._env import InXLinkEnv
from ._fading import ar1_correlation, ar1_fading, block_fading
from ._fbl import outage_probability, required_sinr, required_sinr_table
from ._interference import interferer_power, mean_inrs
from ._link import (
    LinkConstants,
    action_to_physical,
    dual_update,
    link_constants,
    link_step,
    observe,
    physical_to_action,
)
from ._policies import (
    CausalHistoryPolicy,
    CausalPolicy,
    least_energy,
)
from ._protocol import Policy
from ._references import (
    REFERENCE_POLICIES,
    SWEEP_PARAMS,
    SweepParam,
    make_reference,
    reference_params,
)
from ._scenarios import (
    DEFAULT_SCENARIO,
    PHYSICS_FIELDS,
    SCENARIOS,
    Scenario,
    formulation_of,
    get_scenario,
    scenario_config,
    scenario_of,
)
from ._suggest import closest_name, did_you_mean

ENV_ID = "linkadapt/InXLink-v0"
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="linkadapt.envs._env:InXLinkEnv")

__all__ = [
    "DEFAULT_SCENARIO",
    "PHYSICS_FIELDS",
    "SCENARIOS",
    "CausalHistoryPolicy",
    "CausalPolicy",
    "CausalTable",
    "Scenario",
    "fit_causal",
    "get_scenario",
    "scenario_config",
    "scenario_of",
    "formulation_of",
    "closest_name",
    "did_you_mean",
    "EDGE_TOL_DB",
    "ENV_ID",
    "ConditionedPolicy",
    "OmegaConditioned",
    "W1_SCALES",
    "check_w1_scale",
    "draw_w1",
    "omega_feature",
    "FORMULATIONS",
    "Edge",
    "SweepParam",
    "dual_update",
    "feasibility_edge",
    "obs_dependence_db",
    "policy_diagnostics",
    "formulation",
    "REFERENCE_POLICIES",
    "SWEEP_PARAMS",
    "TEST_STREAM",
    "TRAIN_STREAM",
    "VALIDATION_STREAM",
    "ConfigError",
    "EpisodeChannel",
    "InXLinkEnv",
    "LinkConstants",
    "Policy",
    "ScenarioConfig",
    "SimResult",
    "SlotArrays",
    "action_to_physical",
    "ar1_correlation",
    "ar1_fading",
    "block_fading",
    "draw_episode",
    "draw_episodes",
    "draw_gains",
    "episode_rng",
    "episode_seeds",
    "train_seed",
    "field_docs",
    "field_names",
    "interferer_power",
    "least_energy",
    "link_constants",
    "link_step",
    "make_reference",
    "reference_params",
    "mean_inrs",
    "metrics",
    "observe",
    "outage_probability",
    "parse_overrides",
    "physical_to_action",
    "required_sinr",
    "required_sinr_table",
    "simulate",
    "summarize",
]
