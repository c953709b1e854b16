"""Hyperparameters: the paper's MADQN, our tuned preset, every algorithm's defaults and the random-search space.

With :func:`sb3_wildfire.make_vec_env` every drone is one slot of the vector env, so ``DQN`` built with
these arguments is the paper's MADQN: one Q-network and one target network shared by all drones (two
hidden layers of 512 and 256 ReLU units), trained from one replay buffer that every drone feeds::

    from stable_baselines3 import DQN
    from sb3_wildfire import make_vec_env
    from sb3_wildfire.algos.presets import PAPER_DQN_KWARGS

    model = DQN("MlpPolicy", make_vec_env(n_envs=8, seed=0), seed=0, **PAPER_DQN_KWARGS)

:func:`tuned_dqn_kwargs` gives our settings, which keep the paper's network and reach its score far sooner;
:func:`default_hyperparams` gives each algorithm's keyword arguments for a preset, and
:func:`sample_tuned_madqn_params` samples around our preset and :func:`sample_madqn_params` is the paper's
random-search space (``sb3-wildfire tune``, ``--preset tuned`` or ``paper``, and rl-zoo3's ``--optimize``).
"""

from __future__ import annotations

import copy
from typing import Any

from torch import nn

from sb3_wildfire.algos import ALGORITHMS, ALGOS, PRESETS
from sb3_wildfire.algos.mappo import DictEntry, StateCNN
from sb3_wildfire.algos.torch_layers import ScaledObservation, observation_scale
from sb3_wildfire.common.validation import check_choice, check_int
from sb3_wildfire.envs.config import WildfireConfig

__all__ = [
    "DEFAULT_HYPERPARAMS",
    "MADQN_POLICY_KWARGS",
    "PAPER_DQN_KWARGS",
    "QRDQN_N_QUANTILES",
    "default_hyperparams",
    "merge_hyperparams",
    "observation_scale",
    "sample_guidance_params",
    "sample_guided_madqn_params",
    "sample_madqn_params",
    "sample_tuned_madqn_params",
    "tuned_dqn_kwargs",
]

#: Two fully connected hidden layers of 512 and 256 ReLU units (the paper's section II-B).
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


def tuned_dqn_kwargs(total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None) -> dict[str, Any]:
    """Return our DQN settings for the shared MADQN, which reach the paper's 0.90 far sooner (docs/results.md).

    Against :data:`PAPER_DQN_KWARGS`: observations scaled to order 1 (:func:`observation_scale`), discount
    0.90 (not 0.98), one gradient step of batch 512 per vector step (``train_freq=1``) at learning rate 2e-4,
    a target network copied every 20,000 timesteps, and exploration decaying linearly from 1.0 to 0.05 over
    the first 150,000 timesteps (hence the dependence on ``total_timesteps``). The network (512-256 ReLU) is
    the paper's. Version 0.2 took four gradient steps of batch 128 at 1e-4 (the same samples per step): one
    step of 512 moves more samples per second, most of all on two torch threads (``bench train
    --versus-previous`` runs both; docs/results.md), and reached 0.90 in fewer fires.
    """
    total_timesteps = check_int("total_timesteps", total_timesteps, 1)
    return {
        "learning_rate": 2e-4,
        "gamma": 0.90,
        "batch_size": 512,
        "buffer_size": 1_000_000,
        "learning_starts": 100,
        "train_freq": 1,
        "gradient_steps": 1,
        "target_update_interval": 20_000,
        "exploration_initial_eps": 1.0,
        "exploration_final_eps": 0.05,
        "exploration_fraction": min(1.0, 150_000 / total_timesteps),
        "policy_kwargs": {
            **MADQN_POLICY_KWARGS,
            "features_extractor_class": ScaledObservation,
            "features_extractor_kwargs": {"scale": observation_scale(grid_size, weather)},
        },
    }


#: Quantiles of our QR-DQN (sb3-contrib's default is 200): the quantile Huber loss compares every pair of
#: quantiles, so its cost grows with their square (docs/results.md measures it); rl-zoo3 uses 10 to 25 on
#: its small control tasks.
QRDQN_N_QUANTILES = 25


def dqn_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return DQN's keyword arguments: :func:`tuned_dqn_kwargs` for ``"tuned"``, the paper's for ``"paper"``."""
    if preset == "tuned":
        return tuned_dqn_kwargs(total_timesteps, grid_size, weather)
    return copy.deepcopy(PAPER_DQN_KWARGS)


def qrdqn_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return QR-DQN's keyword arguments: DQN's, with :data:`QRDQN_N_QUANTILES` quantiles."""
    kwargs = dqn_defaults(preset, total_timesteps, grid_size, weather)
    kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], "n_quantiles": QRDQN_N_QUANTILES}
    return kwargs


#: Slots of the default vector env (8 forests of 5 drones): the on-policy presets' minibatch sizes assume it.
DEFAULT_SLOTS = 40


def _scaled_policy(grid_size: int, weather: WildfireConfig | None, separate: bool = True) -> dict[str, Any]:
    """Return the 512-256 ReLU network over scaled observations; ``separate``: an actor and a critic of that shape."""
    net_arch: Any = {"pi": [512, 256], "vf": [512, 256]} if separate else [512, 256]
    return {
        "net_arch": net_arch,
        "activation_fn": nn.ReLU,
        "features_extractor_class": ScaledObservation,
        "features_extractor_kwargs": {"scale": observation_scale(grid_size, weather)},
    }


def _paper_or(preset: str, tuned: dict[str, Any]) -> dict[str, Any]:
    return tuned if preset == "tuned" else {"policy_kwargs": copy.deepcopy(MADQN_POLICY_KWARGS)}


def ppo_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return PPO's keyword arguments (and MAPPO's but for the critic): the shared PPO (IPPO) for ``"tuned"``.

    ``"tuned"`` is the best trial of ``sb3-wildfire tune --algo ppo`` (6 trials of 100,000 timesteps, values
    to 3 significant figures; docs/results.md): 32 steps per slot (1,280 transitions per rollout at the
    default 40 slots), 2 minibatches, 10 epochs, learning rate 2.67e-4, discount 0.90, GAE 0.92, clip 0.1,
    entropy 0.0373, value coefficient 0.585, a separate 512-256 actor and critic over the scaled observations
    (:func:`observation_scale`). The search started from MAPPO's settings (Yu et al., 2022, "The Surprising
    Effectiveness of PPO in Cooperative Multi-Agent Games": 128 steps, 2 minibatches, 10 epochs, 5e-4,
    0.99, 0.95, 0.2, 0.01). ``"paper"``: the paper's network on SB3's defaults.
    """
    return _paper_or(
        preset,
        {
            "n_steps": 32,
            "batch_size": 32 * DEFAULT_SLOTS // 2,
            "n_epochs": 10,
            "learning_rate": 2.67e-4,
            "gamma": 0.90,
            "gae_lambda": 0.92,
            "clip_range": 0.1,
            "ent_coef": 0.0373,
            "vf_coef": 0.585,
            "policy_kwargs": _scaled_policy(grid_size, weather),
        },
    )


def maskable_ppo_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return MaskablePPO's keyword arguments: the best trial of ``tune --algo ppo-mask`` for ``"tuned"``.

    64 steps per slot, one minibatch (2,560 transitions at 40 slots), 20 epochs, learning rate 2.65e-4,
    discount 0.95, GAE 0.92, clip 0.1, entropy 0.0263, value coefficient 0.526, a separate 512-256 actor and
    critic over the scaled observations. ``"paper"``: the paper's network on sb3-contrib's defaults.
    """
    return _paper_or(
        preset,
        {
            "n_steps": 64,
            "batch_size": 64 * DEFAULT_SLOTS,
            "n_epochs": 20,
            "learning_rate": 2.65e-4,
            "gamma": 0.95,
            "gae_lambda": 0.92,
            "clip_range": 0.1,
            "ent_coef": 0.0263,
            "vf_coef": 0.526,
            "policy_kwargs": _scaled_policy(grid_size, weather),
        },
    )


def mappo_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return MAPPO's keyword arguments: :func:`ppo_defaults` with a critic of the global state.

    The policy is :class:`~sb3_wildfire.algos.mappo.CentralCriticPolicy`: the actor is PPO's 512-256 ReLU network of
    the drone's scaled features (``"obs"``), the critic a 4x4 convolution of stride 4 (32 channels) of the
    forest's state planes (``"state"``, :class:`~sb3_wildfire.algos.mappo.StateCNN`) then 256 ReLU units. ``"paper"``:
    the same networks, the actor of unscaled features, on SB3's defaults.
    """
    kwargs = ppo_defaults(preset, total_timesteps, grid_size, weather)
    scale = observation_scale(grid_size, weather) if preset == "tuned" else None
    kwargs["policy_kwargs"] = {
        "net_arch": {"pi": [512, 256], "vf": [256]},
        "activation_fn": nn.ReLU,
        "features_extractor_class": DictEntry,
        "features_extractor_kwargs": {"key": "obs", "scale": scale},
        "critic_extractor_class": StateCNN,
        "critic_extractor_kwargs": {"key": "state", "layers": [[32, 4, 4]]},
    }
    return kwargs


def recurrent_ppo_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return RecurrentPPO's keyword arguments: the best trial of ``tune --algo ppo-lstm`` for ``"tuned"``.

    64 steps per slot, 8 minibatches (320 transitions each at 40 slots), 5 epochs, learning rate 1.04e-3,
    discount 0.98, GAE 0.95, clip 0.2, entropy 0.024, value coefficient 0.769, an LSTM of 128 units before a
    separate 512-256 actor and critic over the scaled observations. ``"paper"``: the paper's network on
    sb3-contrib's defaults.
    """
    return _paper_or(
        preset,
        {
            "n_steps": 64,
            "batch_size": 64 * DEFAULT_SLOTS // 8,
            "n_epochs": 5,
            "learning_rate": 1.04e-3,
            "gamma": 0.98,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.024,
            "vf_coef": 0.769,
            "policy_kwargs": {**_scaled_policy(grid_size, weather), "lstm_hidden_size": 128},
        },
    )


def a2c_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return A2C's keyword arguments: for ``"tuned"``, the best trial of ``tune --algo a2c`` (its first).

    ``"tuned"``: 8 steps per slot (320 transitions per update at 40 slots), learning rate 5e-4 (SB3's RMSprop),
    discount 0.99, GAE 0.95, entropy 0.01, a separate 512-256 actor and critic over scaled observations: the
    search's starting point (MAPPO's discount, GAE and entropy), which none of its other 5 trials beat.
    """
    return _paper_or(
        preset,
        {
            "n_steps": 8,
            "learning_rate": 5e-4,
            "gamma": 0.99,
            "gae_lambda": 0.95,
            "ent_coef": 0.01,
            "policy_kwargs": _scaled_policy(grid_size, weather),
        },
    )


def trpo_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return TRPO's keyword arguments: the best trial of ``tune --algo trpo`` for ``"tuned"``.

    32 steps per slot, the critic's 10 updates per rollout on one minibatch (1,280 transitions at 40 slots),
    critic learning rate 2.9e-3, KL target 0.05, discount 0.90, GAE 0.98, one 512-256 network shared by actor
    and critic, over the scaled observations.
    """
    return _paper_or(
        preset,
        {
            "n_steps": 32,
            "batch_size": 32 * DEFAULT_SLOTS,
            "learning_rate": 2.9e-3,
            "gamma": 0.90,
            "gae_lambda": 0.98,
            "target_kl": 0.05,
            "n_critic_updates": 10,
            "policy_kwargs": _scaled_policy(grid_size, weather, separate=False),
        },
    )


def ars_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return ARS's keyword arguments: the best trial of ``tune --algo ars`` for ``"tuned"``.

    2 directions, both kept, noise 0.05, learning rate 0.009, a network of 64 units. ARS evaluates each of
    its ``2 * n_delta`` candidate policies on whole fires (one drone episode per slot of the default 40), so a
    small population gets more updates from a budget; sb3-contrib's ARS policy takes no features extractor,
    so it sees the raw features. ``"paper"``: the paper's 512-256 network on sb3-contrib's defaults.
    """
    if preset != "tuned":
        return {"policy_kwargs": {"net_arch": [512, 256], "activation_fn": nn.ReLU}}
    return {
        "n_delta": 2,
        "n_top": 2,
        "delta_std": 0.05,
        "learning_rate": 0.009,
        "n_eval_episodes": DEFAULT_SLOTS,
        "policy_kwargs": {"net_arch": [64]},
    }


def shared_network_defaults(
    preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return the keyword arguments of an algorithm without presets: the paper's 512-256 network, SB3's defaults."""
    return {"policy_kwargs": copy.deepcopy(MADQN_POLICY_KWARGS)}


#: Keyword arguments of the paper's preset for each algorithm (the same 512-256 ReLU network everywhere), as
#: the registry's defaults give them.
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "dqn": dqn_defaults("paper", 1),
    "qrdqn": qrdqn_defaults("paper", 1),
    "ppo": ppo_defaults("paper", 1),
    "a2c": a2c_defaults("paper", 1),
}


def merge_hyperparams(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """Return ``base`` updated with ``update``, their ``policy_kwargs`` merged key by key (a new dict).

    So ``{"policy_kwargs": {"net_arch": [64]}}`` over a preset changes the network and keeps its observation
    scaling (``train``'s ``hyperparams``, a search's trials).
    """
    merged = {**base, **update}
    if isinstance(update.get("policy_kwargs"), dict) and isinstance(base.get("policy_kwargs"), dict):
        merged["policy_kwargs"] = {**base["policy_kwargs"], **update["policy_kwargs"]}
    return merged


def default_hyperparams(
    algo: str, preset: str, total_timesteps: int, grid_size: int = 32, weather: WildfireConfig | None = None
) -> dict[str, Any]:
    """Return the keyword arguments of ``algo`` for ``preset`` (a new dict, free to change).

    Each algorithm's entry in :data:`~sb3_wildfire.algos.ALGORITHMS` names its defaults: ``"tuned"`` is each
    algorithm's own settings (:func:`tuned_dqn_kwargs` for DQN and QR-DQN, :func:`ppo_defaults`,
    :func:`a2c_defaults`, :func:`trpo_defaults`, :func:`ars_defaults`, :func:`recurrent_ppo_defaults`,
    :func:`mappo_defaults`), ``"paper"`` the paper's DQN and, for the others, the paper's network on their
    library's defaults. A guided algorithm (``guided-dqn``,
    ``guided-qrdqn``) gets those of the algorithm it guides, guidance off.
    """
    check_choice("algo", algo, ALGOS)
    check_choice("preset", preset, PRESETS)
    total_timesteps = check_int("total_timesteps", total_timesteps, 1)
    return ALGORITHMS[algo].default_kwargs(preset, total_timesteps, grid_size, weather)


def sample_madqn_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample DQN keyword arguments from the paper's random-search space, the 512-256 ReLU network kept.

    Learning rate log-uniform in [1e-5, 1e-3], discount in [0.9, 0.999], a fixed exploration rate in
    [0.01, 0.3], batch size in {16, 32, 64, 128, 256}, over :data:`PAPER_DQN_KWARGS`. The signature is
    rl-zoo3's sampler signature; ``sb3-wildfire tune --preset paper`` samples it.
    """
    epsilon = trial.suggest_float("exploration_final_eps", 0.01, 0.3)
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "gamma": trial.suggest_float("gamma", 0.9, 0.999),
        "exploration_initial_eps": epsilon,
        "exploration_final_eps": epsilon,
        "batch_size": trial.suggest_categorical("batch_size", [16, 32, 64, 128, 256]),
        "policy_kwargs": dict(MADQN_POLICY_KWARGS),
    }


#: The search space around our tuned preset (:func:`sample_tuned_madqn_params`); the preset is inside it.
TUNED_SEARCH_SPACE: dict[str, Any] = {
    "learning_rate": (1e-5, 1e-3),
    "gamma": (0.8, 0.99),
    "exploration_final_eps": (0.01, 0.2),
    "batch_size": [32, 64, 128, 256, 512],
    "gradient_steps": [1, 2, 4, 8],
    "target_update_interval": [5_000, 10_000, 20_000, 40_000],
}


def sample_tuned_madqn_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample DQN keyword arguments around our tuned preset (:func:`tuned_dqn_kwargs`), to be merged over it.

    Learning rate log-uniform in [1e-5, 1e-3], discount uniform in [0.8, 0.99], the final exploration rate
    (epsilon still decays from 1.0) uniform in [0.01, 0.2], batch size in {32, 64, 128, 256, 512}, gradient
    steps per vector step in {1, 2, 4, 8} and the target network's copy interval in {5k, 10k, 20k, 40k}
    timesteps (:data:`TUNED_SEARCH_SPACE`). The network, the observation scaling, ``train_freq`` and the
    exploration schedule's length are the preset's, so no ``policy_kwargs`` is returned: rl-zoo3's
    ``--optimize`` merges these over ``zoo_configs/dqn.yml``, and ``sb3-wildfire tune`` (its default
    ``--preset tuned``) over :func:`tuned_dqn_kwargs`. The signature is rl-zoo3's sampler signature.
    """
    space = TUNED_SEARCH_SPACE
    return {
        "learning_rate": trial.suggest_float("learning_rate", *space["learning_rate"], log=True),
        "gamma": trial.suggest_float("gamma", *space["gamma"]),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", *space["exploration_final_eps"]),
        "batch_size": trial.suggest_categorical("batch_size", space["batch_size"]),
        "gradient_steps": trial.suggest_categorical("gradient_steps", space["gradient_steps"]),
        "target_update_interval": trial.suggest_categorical("target_update_interval", space["target_update_interval"]),
    }


#: The guidance part of the search space (:func:`sample_guidance_params`); ``guide`` ranges over the guides of
#: the heuristics registry (:func:`~sb3_wildfire.guidance.config.guide_names`: none, greedy, oracle, coordinated and any
#: registered since), read when a trial samples.
GUIDED_SEARCH_SPACE: dict[str, Any] = {
    "guide_fraction": (0.0, 1.0),
    "demo_fires": [0, 10, 50, 200],
    "margin_weight": [0.0, 1.0],
    "pretrain_steps": [0, 1000, 3000],
}


def sample_guidance_params(trial: Any) -> dict[str, Any]:
    """Sample heuristic guidance for ``guided-dqn``: the keywords :class:`~sb3_wildfire.guidance.GuidedDQN` adds.

    ``guide`` among the guides (none, greedy, oracle, coordinated and any heuristic registered since); with a guide,
    ``guide_fraction`` uniform in [0, 1], ``demo_fires`` in {0, 10, 50, 200} and, with demonstrations,
    ``margin_weight`` in {0, 1} and ``pretrain_steps`` in {0, 1000, 3000} (:data:`GUIDED_SEARCH_SPACE`; the
    conditional parameters are not sampled where they mean nothing).
    """
    from sb3_wildfire.guidance.config import guide_names

    space = GUIDED_SEARCH_SPACE
    guide = trial.suggest_categorical("guide", list(guide_names()))
    params: dict[str, Any] = {"guide": guide}
    if guide != "none":
        params["guide_fraction"] = trial.suggest_float("guide_fraction", *space["guide_fraction"])
        params["demo_fires"] = trial.suggest_categorical("demo_fires", space["demo_fires"])
        if params["demo_fires"]:
            params["margin_weight"] = trial.suggest_categorical("margin_weight", space["margin_weight"])
            params["pretrain_steps"] = trial.suggest_categorical("pretrain_steps", space["pretrain_steps"])
    return params


def sample_guided_madqn_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample :func:`sample_tuned_madqn_params`'s space and :func:`sample_guidance_params` for ``guided-dqn``.

    The same signature as rl-zoo3's samplers, so it serves rl-zoo3's ``--optimize`` with ``--algo
    guided-dqn`` (over ``zoo_configs/guided-dqn.yml``) and ``sb3-wildfire tune --guided``.
    """
    return {**sample_tuned_madqn_params(trial, n_actions, n_envs, additional_args), **sample_guidance_params(trial)}


#: The hyperparameter sampler of each preset (``sb3-wildfire tune --preset``).
PRESET_SAMPLERS = {"tuned": sample_tuned_madqn_params, "paper": sample_madqn_params}


# ------------------------------------------------------------------ the search space of every algorithm
def _slots(n_envs: int) -> int:
    # the samplers' ``n_envs`` is the vector env's number of slots (``sb3-wildfire tune`` passes forests x drones)
    return max(int(n_envs), 1)


def _gae_params(trial: Any) -> dict[str, Any]:
    return {
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.8, 0.9, 0.92, 0.95, 0.98, 1.0]),
    }


def _actor_critic(trial: Any, additional_args: dict) -> dict[str, Any]:
    """Sample the network: a 512-256 actor and critic, separate or sharing their layers (merged over the preset's)."""
    separate = trial.suggest_categorical("separate_networks", [True, False])
    return {"net_arch": {"pi": [512, 256], "vf": [512, 256]} if separate else [512, 256]}


def sample_maskable_ppo_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample MaskablePPO's keyword arguments (and RecurrentPPO's but for its LSTM), after rl-zoo3's PPO sampler.

    Rollout length per slot in {32, 64, 128, 256}, minibatches per rollout in {1, 2, 4, 8} (the batch size is
    the rollout over them), epochs in {3, 5, 10, 20}, learning rate log-uniform in [1e-5, 3e-3], discount and
    GAE in rl-zoo3's sets, clip range in {0.1, 0.2, 0.3}, entropy coefficient log-uniform in [1e-4, 0.05],
    value coefficient in [0.25, 1], and whether actor and critic have separate 512-256 networks (the
    network's shape is kept). The preset's values are in the space. ``n_envs`` is the number of slots
    (forests x drones).
    """
    n_steps = trial.suggest_categorical("n_steps", [32, 64, 128, 256])
    minibatches = trial.suggest_categorical("n_minibatches", [1, 2, 4, 8])
    params = {
        "n_steps": n_steps,
        "batch_size": max(n_steps * _slots(n_envs) // minibatches, 1),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10, 20]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "vf_coef": trial.suggest_float("vf_coef", 0.25, 1.0),
        **_gae_params(trial),
    }
    params["policy_kwargs"] = _actor_critic(trial, additional_args)
    return params


def sample_ppo_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample the shared PPO's (IPPO's) keyword arguments: :func:`sample_maskable_ppo_params` and reward normalization.

    ``normalize_reward`` in {False, True} trains on rewards over a running estimate of the discounted return's
    spread (:data:`sb3_wildfire.runs.train.ENV_HYPERPARAMS`), which also puts the critic's targets on a scale of
    order 1: SB3's PPO has no separate value normalization (PopArt), so this is the one normalization of the
    value targets the search has.
    """
    params = sample_maskable_ppo_params(trial, n_actions, n_envs, additional_args)
    params["normalize_reward"] = trial.suggest_categorical("normalize_reward", [False, True])
    return params


def sample_recurrent_ppo_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample RecurrentPPO's keyword arguments: :func:`sample_maskable_ppo_params` and an LSTM of 32, 64 or 128 units."""
    params = sample_maskable_ppo_params(trial, n_actions, n_envs, additional_args)
    params["policy_kwargs"]["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [32, 64, 128])
    return params


def sample_a2c_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample A2C's keyword arguments, after rl-zoo3's A2C sampler, the network's shape kept.

    Steps per slot in {4, 8, 16, 32}, learning rate log-uniform in [1e-5, 3e-3], discount and GAE in
    rl-zoo3's sets, entropy coefficient log-uniform in [1e-4, 0.05], value coefficient in [0.25, 1], and
    separate or shared 512-256 actor and critic.
    """
    params = {
        "n_steps": trial.suggest_categorical("n_steps", [4, 8, 16, 32]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "vf_coef": trial.suggest_float("vf_coef", 0.25, 1.0),
        **_gae_params(trial),
    }
    params["policy_kwargs"] = _actor_critic(trial, additional_args)
    return params


def sample_trpo_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample TRPO's keyword arguments, after rl-zoo3's TRPO sampler, the network's shape kept.

    Rollout length per slot in {32, 64, 128, 256}, critic minibatches in {1, 2, 4, 8}, critic learning rate
    log-uniform in [1e-5, 1e-2], KL target in {0.005, 0.01, 0.02, 0.05}, critic updates in {5, 10, 20},
    discount and GAE in rl-zoo3's sets, separate or shared 512-256 actor and critic.
    """
    n_steps = trial.suggest_categorical("n_steps", [32, 64, 128, 256])
    minibatches = trial.suggest_categorical("n_minibatches", [1, 2, 4, 8])
    params = {
        "n_steps": n_steps,
        "batch_size": max(n_steps * _slots(n_envs) // minibatches, 1),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True),
        "target_kl": trial.suggest_categorical("target_kl", [0.005, 0.01, 0.02, 0.05]),
        "n_critic_updates": trial.suggest_categorical("n_critic_updates", [5, 10, 20]),
        **_gae_params(trial),
    }
    params["policy_kwargs"] = _actor_critic(trial, additional_args)
    return params


def sample_ars_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Sample ARS's keyword arguments, after rl-zoo3's ARS sampler.

    Directions in {2, 4, 8} (the best half or all of them kept), exploration noise in {0.01, 0.025, 0.05,
    0.1}, learning rate log-uniform in [0.005, 0.1], and a linear policy or a network of 64 or 64-64 units.
    """
    n_delta = trial.suggest_categorical("n_delta", [2, 4, 8])
    keep_all = trial.suggest_categorical("keep_all_directions", [False, True])
    arch = trial.suggest_categorical("net_arch", ["linear", "64", "64-64"])
    return {
        "n_delta": n_delta,
        "n_top": n_delta if keep_all else max(n_delta // 2, 1),
        "delta_std": trial.suggest_categorical("delta_std", [0.01, 0.025, 0.05, 0.1]),
        "learning_rate": trial.suggest_float("learning_rate", 0.005, 0.1, log=True),
        "policy_kwargs": {"net_arch": {"linear": [], "64": [64], "64-64": [64, 64]}[arch]},
    }


#: The trial that stands for each algorithm's tuned preset in its search space (``sb3-wildfire tune`` runs it
#: first in a new study, so a search never ends below the preset it started from).
PRESET_TRIALS: dict[str, dict[str, Any]] = {
    "dqn": {
        "learning_rate": 2e-4, "gamma": 0.9, "exploration_final_eps": 0.05, "batch_size": 512, "gradient_steps": 1,
        "target_update_interval": 20_000,
    },
    "ppo": {
        "n_steps": 32, "n_minibatches": 2, "n_epochs": 10, "learning_rate": 2.67e-4, "clip_range": 0.1,
        "ent_coef": 0.0373, "vf_coef": 0.585, "gamma": 0.9, "gae_lambda": 0.92, "separate_networks": True,
        "normalize_reward": False,
    },
    "a2c": {
        "n_steps": 8, "learning_rate": 5e-4, "ent_coef": 0.01, "vf_coef": 0.5, "gamma": 0.99, "gae_lambda": 0.95,
        "separate_networks": True,
    },
    "trpo": {
        "n_steps": 32, "n_minibatches": 1, "learning_rate": 2.9e-3, "target_kl": 0.05, "n_critic_updates": 10,
        "gamma": 0.9, "gae_lambda": 0.98, "separate_networks": False,
    },
    "ars": {"n_delta": 2, "keep_all_directions": True, "net_arch": "64", "delta_std": 0.05, "learning_rate": 0.009},
}  # fmt: skip
PRESET_TRIALS["qrdqn"] = PRESET_TRIALS["dqn"]
PRESET_TRIALS["ppo-mask"] = {
    "n_steps": 64, "n_minibatches": 1, "n_epochs": 20, "learning_rate": 2.65e-4, "clip_range": 0.1,
    "ent_coef": 0.0263, "vf_coef": 0.526, "gamma": 0.95, "gae_lambda": 0.92, "separate_networks": True,
}  # fmt: skip
PRESET_TRIALS["ppo-lstm"] = {
    "n_steps": 64, "n_minibatches": 8, "n_epochs": 5, "learning_rate": 1.04e-3, "clip_range": 0.2, "ent_coef": 0.024,
    "vf_coef": 0.769, "gamma": 0.98, "gae_lambda": 0.95, "separate_networks": True, "lstm_hidden_size": 128,
}  # fmt: skip
