"""``GuidedDQN``: SB3's DQN with heuristic guidance and DQfD's large-margin loss."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from torch.nn import functional as F

from sb3_wildfire.guidance.config import split_guidance, with_guidance_signature
from sb3_wildfire.guidance.mixin import GuidanceMixin

__all__ = ["GuidedDQN"]


@with_guidance_signature
class GuidedDQN(GuidanceMixin, DQN):
    """SB3's ``DQN`` with heuristic guidance (docs/guides/guidance.md says what each kind of guidance does).

    :param policy: as ``DQN``
    :param env: the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` (any VecEnv with a guide that reads the
        drones' own observations and no demonstrations)
    :param kwargs: the guidance keywords, written once in :data:`~sb3_wildfire.guidance.config.GUIDE_KWARGS` with
        their defaults and in :data:`~sb3_wildfire.guidance.config.GUIDE_HELP` with what each does (``guide``,
        ``guide_fraction``, ``guide_decay``, ``demo_fires``, ``protect_demos``, ``margin_weight``, ``margin``,
        ``pretrain_steps``; ``inspect.signature`` lists them), then ``DQN``'s other keyword arguments
    """

    def __init__(self, policy: Any, env: Any, **kwargs: Any) -> None:
        self._init_guidance(**split_guidance(kwargs))
        super().__init__(policy, env, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """DQN's training step; with ``margin_weight > 0``, plus the margin loss on demonstration rows."""
        if self.margin_weight == 0:
            return super().train(gradient_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses, margin_losses = [], []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_q_values, _ = self.q_net_target(replay_data.next_observations).max(dim=1)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values.reshape(-1, 1)
            all_q_values = self.q_net(replay_data.observations)
            current_q_values = th.gather(all_q_values, dim=1, index=replay_data.actions.long())
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            margin_loss = self._margin_loss(all_q_values, replay_data.actions)
            if margin_loss is not None:
                loss = loss + self.margin_weight * margin_loss
                margin_losses.append(margin_loss.item())
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        if margin_losses:
            self.logger.record("train/margin_loss", np.mean(margin_losses))


GuidedDQN.__module__ = "sb3_wildfire.guidance"
