"""Evaluation over whole fires, the heuristic baselines, the lookahead planner and recorded episodes.

:mod:`~sb3_wildfire.evaluation.scoring` (scores with confidence intervals), :mod:`~sb3_wildfire.evaluation.baselines`,
:mod:`~sb3_wildfire.evaluation.planner` and :mod:`~sb3_wildfire.evaluation.episodes`.

The package re-exports :mod:`~sb3_wildfire.evaluation.scoring`, which imports neither PettingZoo nor SB3.
"""

from __future__ import annotations

from sb3_wildfire.evaluation.scoring import (
    EVAL_SEED,
    MAX_CELLS,
    MAX_PARALLEL,
    EvaluationResult,
    Predictor,
    batch_forests,
    check_episodes,
    check_model_fits,
    component_means,
    evaluate,
    mean_ci,
    scaled_for,
    takes_action_masks,
)

__all__ = [
    "EVAL_SEED",
    "MAX_CELLS",
    "MAX_PARALLEL",
    "EvaluationResult",
    "Predictor",
    "batch_forests",
    "check_episodes",
    "check_model_fits",
    "component_means",
    "evaluate",
    "mean_ci",
    "scaled_for",
    "takes_action_masks",
]
