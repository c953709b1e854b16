"""Training runs: ``train`` and ``resume``, the run folder, its checkpoints, evaluations and model files.

The modules: :mod:`~sb3_wildfire.runs.train` (``train`` and ``resume``), the run folder and its ``config.json``
(:mod:`~sb3_wildfire.runs.config`), :mod:`~sb3_wildfire.runs.checkpoints`, the exact training state
(:mod:`~sb3_wildfire.runs.train_state`), the replay buffer codec (:mod:`~sb3_wildfire.runs.replay_buffer`),
``evaluations.npz`` (:mod:`~sb3_wildfire.runs.evaluations`), the model-file reader
(:mod:`~sb3_wildfire.runs.model_files`) and the shipped models (:mod:`~sb3_wildfire.runs.pretrained`).
The package re-exports the run-folder modules (the names of version 0.2's ``sb3_wildfire.runs``), which
import neither torch nor SB3.
"""

from __future__ import annotations

from sb3_wildfire.runs.checkpoints import (
    Checkpoint,
    fall_back_from,
    latest_checkpoint,
    never_checkpointed,
    save_checkpoint,
)
from sb3_wildfire.runs.config import (
    CONFIG,
    KEEP_CHECKPOINTS,
    LOCK,
    RunConfig,
    RunFileError,
    check_folder_name,
    check_run_config,
    check_run_subfolders,
    from_json,
    holds_nothing_saved,
    json_ready,
    new_run_dir,
    read_run_config,
    remove_run_temporaries,
    run_config_for,
    set_aside,
    write_run_config,
)
from sb3_wildfire.runs.evaluations import (
    check_evaluations_content,
    elapsed_seconds,
    load_evaluations,
    save_evaluations,
)
from sb3_wildfire.runs.replay_buffer import (
    check_buffer_content,
    load_replay_buffer,
    save_replay_buffer,
)
from sb3_wildfire.runs.train_state import (
    STATE_REBUILT,
    STATE_RESTORED,
    load_train_state,
    reward_normalizer_of,
    save_train_state,
)

__all__ = [
    "CONFIG",
    "KEEP_CHECKPOINTS",
    "LOCK",
    "STATE_REBUILT",
    "STATE_RESTORED",
    "Checkpoint",
    "RunConfig",
    "RunFileError",
    "check_buffer_content",
    "check_evaluations_content",
    "check_folder_name",
    "check_run_config",
    "check_run_subfolders",
    "elapsed_seconds",
    "fall_back_from",
    "from_json",
    "holds_nothing_saved",
    "json_ready",
    "latest_checkpoint",
    "load_evaluations",
    "load_replay_buffer",
    "load_train_state",
    "never_checkpointed",
    "new_run_dir",
    "read_run_config",
    "remove_run_temporaries",
    "reward_normalizer_of",
    "run_config_for",
    "save_checkpoint",
    "save_evaluations",
    "save_replay_buffer",
    "save_train_state",
    "set_aside",
    "write_run_config",
]
