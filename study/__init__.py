"""linkadapt.study — Optuna studies of link adaptation (SPEC §4)."""
