"""Heuristic-guided MADQN: DQN (and QR-DQN) whose exploration and replay buffer a heuristic helps.

The second future-work line of the multi-UAV wildfire containment study, "hybrid approaches that combine
reinforcement learning with heuristic guidance", as a plugin for SB3's off-policy algorithms. Three kinds
of guidance, each off by default and each a constructor keyword (so it is saved with the model):

- **Guided exploration** (``guide``, ``guide_fraction``, ``guide_decay``): where DQN explores (its
  epsilon draw, or the warm-up before ``learning_starts``), each slot takes the heuristic's action with
  probability ``guide_fraction`` instead of the uniform random one. With ``guide_decay > 0`` the
  fraction falls linearly to 0 over that share of training (the share of ``total_timesteps``, as
  ``exploration_fraction``). The heuristic is ``"greedy"`` (:class:`~sb3_wildfire.evaluation.baselines.GreedyPolicy`,
  from the drone's own raw observation: the tuned preset scales features inside the policy network, not
  in the env) or ``"oracle"`` (:class:`~sb3_wildfire.evaluation.baselines.OraclePolicy`, the full map read through the
  training :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: training-time information only; the
  trained Q-network acts on the 15 features, and evaluation never calls the heuristic). SB3's DQN
  draws epsilon once per vector step (every slot explores, or none); the guide decides slot by slot.
- **Demonstrations** (``demo_fires``, ``protect_demos``): before the first timestep, ``demo_fires`` whole
  fires played by the ``guide`` heuristic (``guide_fraction=0`` for demonstrations without guided
  exploration; ``guide="none"`` cannot play them) on a separate vector env of the same
  environment are written to a :class:`DemoReplayBuffer`, one transition per drone per step, with the
  terminal observation as ``next_obs`` on the last step and SB3's timeout handling. They do not count
  towards ``num_timesteps``. Unprotected (default), they are the oldest entries of the buffer and leave it
  as SB3's ring would overwrite them (once ``buffer_size`` transitions came after them, they are gone);
  protected, they are kept for good, beside the ring, and sampled uniformly with it.
- **Large-margin imitation loss** (``margin_weight``, ``margin``; DQN only): DQfD's supervised loss
  (Hester et al. 2018), ``J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)`` with ``l = margin`` for
  ``a != a_E`` and 0 otherwise, averaged over the demonstration rows of each batch and added to the TD
  loss with weight ``margin_weight``.
- **Pre-training** (``pretrain_steps``): DQfD's pre-training phase (Hester et al. 2018): after the
  demonstrations are played and before the first environment step, ``pretrain_steps`` gradient steps of
  the algorithm's own loss (with the margin loss where ``margin_weight > 0``) on batches of
  demonstrations only, the target network copied every :data:`PRETRAIN_TARGET_INTERVAL` steps and at the
  end. They count in ``_n_updates``, not in ``num_timesteps``.

Randomness: SB3's own draws (the global NumPy generator for epsilon and uniform actions, the env's
generator) are left exactly as DQN makes them; every guidance decision (which slots follow the heuristic,
the heuristic's tie-breaks, the demonstration fires' seed) comes from the model's own generator, seeded
with ``[seed, GUIDE_STREAM]`` in ``set_random_seed`` and saved with the model (``_guide_rng_state``), so a
seeded guided run repeats bit for bit and ``guide_fraction=0`` is DQN bit for bit. Unguided training
(``sb3-wildfire train`` without guidance) builds SB3's own ``DQN``, untouched.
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
