"""linkadapt.study.storage — Optuna storages: URLs and their redaction, one retry mechanism,
the journal file, opening a storage and listing its linkadapt studies, the stored names
(schema), and the queries and writes on trial states."""

from ._journal import SafeJournalFileBackend, repair_torn_tail
from ._open import LinkadaptStudy, check_heartbeat, open_storage, open_studies
from ._retry import RetryingRDBStorage, is_transient, with_retries
from ._schema import (
    AVAILABILITY,
    FAIL_REASON_ATTR,
    HEARTBEAT_ATTR,
    META_KEY,
    METRIC_NAMES,
    RETRY_OF_ATTR,
    SHARED_AGENT_ATTR,
    SURPLUS_ATTR,
    WORKER_ATTR,
    StudyMeta,
    availability_constraint,
    is_feasible,
)
from ._trials import (
    LEGACY_CONSTRAINTS_KEY,
    MAX_RETRY,
    RequeueCallback,
    count_states,
    fail_trial,
    live_trials,
    record_result,
    retry_callback,
    store_legacy_constraints,
)
from ._url import DEFAULT_STORAGE, is_journal, recorded_url, redact, resolve_url, sqlite_path

__all__ = [
    "AVAILABILITY",
    "DEFAULT_STORAGE",
    "FAIL_REASON_ATTR",
    "HEARTBEAT_ATTR",
    "LEGACY_CONSTRAINTS_KEY",
    "LinkadaptStudy",
    "MAX_RETRY",
    "META_KEY",
    "METRIC_NAMES",
    "RETRY_OF_ATTR",
    "RequeueCallback",
    "RetryingRDBStorage",
    "SHARED_AGENT_ATTR",
    "SURPLUS_ATTR",
    "SafeJournalFileBackend",
    "StudyMeta",
    "WORKER_ATTR",
    "availability_constraint",
    "check_heartbeat",
    "count_states",
    "fail_trial",
    "is_feasible",
    "is_journal",
    "is_transient",
    "live_trials",
    "open_storage",
    "open_studies",
    "record_result",
    "recorded_url",
    "redact",
    "repair_torn_tail",
    "resolve_url",
    "retry_callback",
    "sqlite_path",
    "store_legacy_constraints",
    "with_retries",
]
