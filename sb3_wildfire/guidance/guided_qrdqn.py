"""``GuidedQRDQN``: sb3-contrib's QR-DQN with heuristic guidance (the ``contrib`` extra)."""

from __future__ import annotations

from typing import Any

from sb3_contrib import QRDQN

from sb3_wildfire.guidance.config import split_guidance, with_guidance_signature
from sb3_wildfire.guidance.mixin import GuidanceMixin

__all__ = ["GuidedQRDQN"]


@with_guidance_signature
class GuidedQRDQN(GuidanceMixin, QRDQN):
    """sb3-contrib's ``QRDQN`` with guided exploration and demonstrations (no margin loss).

    Keywords as :class:`GuidedDQN`, except ``margin_weight``, which must stay 0.
    """

    def __init__(self, policy: Any, env: Any, **kwargs: Any) -> None:
        guidance = split_guidance(kwargs)
        if guidance["margin_weight"]:
            raise ValueError(
                f"`margin_weight` must be 0 for QR-DQN (the margin loss is built for DQN), got {guidance['margin_weight']}"
            )
        self._init_guidance(**guidance)
        super().__init__(policy, env, **kwargs)


GuidedQRDQN.__module__ = "sb3_wildfire.guidance"
