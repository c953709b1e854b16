"""Hyperparameter search with Optuna (:mod:`~sb3_wildfire.tune.study`): the study, its storage and its workers.

Optuna is imported on first use (the ``tune`` extra).
"""

from __future__ import annotations

from sb3_wildfire.tune.study import (
    STORAGE_VARIABLE,
    JournalFileError,
    best_hyperparams,
    check_study_space,
    check_tunable,
    describe,
    import_optuna,
    make_storage,
    mask_url,
    objective,
    open_study,
    run_worker,
)

__all__ = [
    "STORAGE_VARIABLE",
    "JournalFileError",
    "best_hyperparams",
    "check_study_space",
    "check_tunable",
    "describe",
    "import_optuna",
    "make_storage",
    "mask_url",
    "objective",
    "open_study",
    "run_worker",
]
