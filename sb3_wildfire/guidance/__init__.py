"""Heuristic-guided MADQN: DQN (and QR-DQN) whose exploration and replay buffer a heuristic helps.

``GuidedDQN`` and ``GuidedQRDQN`` add guided exploration, demonstration fires, DQfD's large-margin loss and
pre-training to SB3's off-policy algorithms, each a constructor keyword off by default and saved with the
model. What each does, and what it buys: docs/guides/guidance.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_wildfire.common.lazy import lazy_getattr
from sb3_wildfire.guidance.config import (
    DEMO_FORESTS,
    GUIDE_KWARGS,
    GUIDE_STREAM,
    PRETRAIN_TARGET_INTERVAL,
    check_guidance,
    guide_names,
)

if TYPE_CHECKING:
    from sb3_wildfire.guidance.buffers import DemoReplayBuffer
    from sb3_wildfire.guidance.guided_dqn import GuidedDQN
    from sb3_wildfire.guidance.guided_qrdqn import GuidedQRDQN
    from sb3_wildfire.guidance.mixin import GuidanceMixin, wildfire_vec_env

__all__ = [
    "DEMO_FORESTS",
    "GUIDES",
    "GUIDE_KWARGS",
    "GUIDE_STREAM",
    "PRETRAIN_TARGET_INTERVAL",
    "DemoReplayBuffer",
    "GuidanceMixin",
    "GuidedDQN",
    "GuidedQRDQN",
    "check_guidance",
    "guide_names",
    "wildfire_vec_env",
]

_lazy = lazy_getattr(
    __name__,
    {
        "DemoReplayBuffer": "sb3_wildfire.guidance.buffers",
        "GuidanceMixin": "sb3_wildfire.guidance.mixin",
        "wildfire_vec_env": "sb3_wildfire.guidance.mixin",
        "GuidedDQN": "sb3_wildfire.guidance.guided_dqn",
        "GuidedQRDQN": "sb3_wildfire.guidance.guided_qrdqn",
    },
)


def __getattr__(name: str) -> object:
    if name == "GUIDES":
        return guide_names()
    return _lazy(name)
