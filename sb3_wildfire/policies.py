"""The paper's MADQN network and hyperparameters, as Stable-Baselines3 keyword arguments.

With :func:`sb3_wildfire.make_vec_env` every drone is one slot of the vector env, so ``DQN`` built with
these arguments is the paper's MADQN: one Q-network and one target network shared by all drones (two
hidden layers of 512 and 256 ReLU units), trained from one replay buffer that every drone feeds::

    from stable_baselines3 import DQN
    from sb3_wildfire import make_vec_env
    from sb3_wildfire.policies import PAPER_DQN_KWARGS

    model = DQN("MlpPolicy", make_vec_env(n_envs=8, seed=0), seed=0, **PAPER_DQN_KWARGS)
"""

from __future__ import annotations

from typing import Any

from torch import nn

__all__ = ["MADQN_POLICY_KWARGS", "PAPER_DQN_KWARGS"]

#: Two fully connected hidden layers of 512 and 256 ReLU units (PAPER.md section II-B).
MADQN_POLICY_KWARGS: dict[str, Any] = {"net_arch": [512, 256], "activation_fn": nn.ReLU}

#: The paper's random-search optimum: learning rate 1e-4, discount 0.98, epsilon fixed at 0.15, batch 32.
#: Everything the paper does not state keeps SB3's ``DQN`` default.
PAPER_DQN_KWARGS: dict[str, Any] = {
    "learning_rate": 1e-4,
    "gamma": 0.98,
    "exploration_initial_eps": 0.15,
    "exploration_final_eps": 0.15,
    "batch_size": 32,
    "policy_kwargs": MADQN_POLICY_KWARGS,
}
