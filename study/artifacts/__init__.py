"""linkadapt.study.artifacts — a trial's folder on disk: written aside and renamed into place
atomically, sealed once its trial is COMPLETE, set aside otherwise, hashed, checked against the
stored hashes, found again beside a storage that moved with it, and registered with Optuna's
artifact store."""

from ._folder import (
    COMPLETE_MARKER,
    OWNER_FILE,
    PARTIAL_GLOB,
    check_owner,
    claim_folder,
    fsync_path,
    fsync_tree,
    parse_partial,
    partial_name,
    place,
    seal,
    seal_complete,
    set_aside,
)
from ._hashes import artifact_hashes, sha256_bytes, sha256_file
from ._locate import locate_artifact_dir
from ._store import ARTIFACTS_DIR, artifact_store
from ._verify import ARTIFACT_FILES, LEARNER_ARTIFACT_FILES, find_missing_artifacts
from ._write import write_artifacts, write_curve

__all__ = [
    "ARTIFACTS_DIR",
    "ARTIFACT_FILES",
    "COMPLETE_MARKER",
    "OWNER_FILE",
    "LEARNER_ARTIFACT_FILES",
    "PARTIAL_GLOB",
    "artifact_hashes",
    "artifact_store",
    "check_owner",
    "claim_folder",
    "find_missing_artifacts",
    "fsync_path",
    "fsync_tree",
    "locate_artifact_dir",
    "parse_partial",
    "partial_name",
    "place",
    "seal",
    "seal_complete",
    "set_aside",
    "sha256_bytes",
    "sha256_file",
    "write_artifacts",
    "write_curve",
]
