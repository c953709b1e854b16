"""Stable-Baselines3 callbacks for the wildfire envs, installed as ``sb3_wildfire.callbacks``."""

from sb3_wildfire.callbacks.checkpoint import RunCheckpointCallback, StopOnSignalCallback
from sb3_wildfire.callbacks.evaluation import WildfireEvalCallback
from sb3_wildfire.callbacks.hparams import HPARAM_METRICS, WildfireHParamsCallback
from sb3_wildfire.callbacks.metrics import EXPLORATION_TAGS, METRIC_TAGS, WildfireMetricsCallback
from sb3_wildfire.callbacks.render import RenderEpisodeCallback

__all__ = [
    "EXPLORATION_TAGS",
    "HPARAM_METRICS",
    "METRIC_TAGS",
    "RenderEpisodeCallback",
    "RunCheckpointCallback",
    "StopOnSignalCallback",
    "WildfireEvalCallback",
    "WildfireHParamsCallback",
    "WildfireMetricsCallback",
]
