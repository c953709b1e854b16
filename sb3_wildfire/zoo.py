"""rl-zoo3 glue: the parameter-sharing ``vec_env_wrapper`` and a MADQN hyperparameter sampler.

``python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo
--conf-file zoo_configs/dqn.yml`` trains the shared MADQN: the YAML's ``vec_env_wrapper`` is
:func:`parameter_sharing`, which replaces rl-zoo3's vector env of ``n_envs`` joint-control forests by a
:class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` of ``n_envs`` forests, one slot per drone.

What rl-zoo3's numbers then mean:

- ``n_envs`` (YAML) is the number of forests; the model sees ``n_envs * n_drones`` slots.
- ``n_timesteps`` (YAML) and ``-n`` count SB3 timesteps: one per drone per step.
- ``--eval-freq`` and ``--save-freq`` are divided by ``n_envs`` by rl-zoo3 and counted in vector steps,
  so they count *forest-steps*: ``--eval-freq 10000`` evaluates every 10,000 / ``n_envs`` vector steps,
  that is every 10,000 * ``n_drones`` timesteps.
- ``--eval-episodes K`` counts drones' episodes (SB3's ``evaluate_policy``); with rl-zoo3's single
  evaluation forest that is ``K / n_drones`` fires, so use a multiple of ``n_drones``. The reported reward
  is a drone's return. For the score over whole fires use ``sb3-wildfire evaluate`` on the saved model.

Importing this module also makes rl-zoo3's ``--optimize`` sample DQN hyperparameters with
:func:`sb3_wildfire.hyperparams.sample_madqn_params` (the paper's four, network kept at 512-256) instead
of rl-zoo3's DQN sampler, which replaces ``net_arch``; this applies to the whole process that imported it.

Heuristic guidance (:mod:`sb3_wildfire.guidance`): importing this module also registers ``guided-dqn``
(:class:`~sb3_wildfire.guidance.GuidedDQN`, whose guidance keywords the YAML carries as any algorithm
keyword) in rl-zoo3's ``ALGOS``, and :func:`~sb3_wildfire.hyperparams.sample_guided_madqn_params` as its
``--optimize`` sampler. rl-zoo3's command reads its ``--algo`` choices before it imports
``--gym-packages``, so run it through this module, which registers first::

    python -m sb3_wildfire.zoo --algo guided-dqn --env sb3_wildfire/Wildfire-v0 \
        --gym-packages sb3_wildfire.zoo --conf-file zoo_configs/guided-dqn.yml
"""

from __future__ import annotations

from stable_baselines3.common.vec_env import VecEnv

from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.hyperparams import sample_guided_madqn_params, sample_madqn_params

__all__ = ["parameter_sharing", "sample_madqn_params"]


def parameter_sharing(venv: VecEnv, seed: int | None = None) -> WildfireVecEnv:
    """Turn rl-zoo3's vector env into the parameter-sharing one (an rl-zoo3 ``vec_env_wrapper``).

    A vector env of ``n`` :class:`WildfireJointEnv` becomes a
    :class:`WildfireVecEnv` of ``n`` forests with the same environment keyword arguments, one slot per drone.

    The joint envs are closed and not used again. The first reset uses ``seed``, or else the seed rl-zoo3
    gave the joint envs (so its evaluation env is seeded too); a model built on the env re-seeds it.
    """
    if not isinstance(venv, VecEnv):
        raise TypeError(f"`venv` must be a VecEnv, got {type(venv).__name__}")
    try:
        (env_kwargs,) = venv.get_attr("env_kwargs", [0])
    except AttributeError:
        env_kwargs = None
    if not isinstance(env_kwargs, dict):
        raise TypeError("parameter_sharing() wraps vector envs of sb3_wildfire/Wildfire-v0 (WildfireJointEnv)")
    n_forests = venv.num_envs
    if seed is None:  # rl-zoo3's make_vec_env(seed=...) left its seed for the first reset
        seed = getattr(venv, "_seeds", [None])[0]
    venv.close()
    return WildfireVecEnv(n_envs=n_forests, seed=seed, **env_kwargs)


def _register_sampler() -> None:
    try:
        from rl_zoo3 import hyperparams_opt, utils
    except ImportError:  # rl-zoo3 is optional
        return
    from sb3_wildfire.guidance import GuidedDQN

    hyperparams_opt.HYPERPARAMS_SAMPLER["dqn"] = sample_madqn_params
    hyperparams_opt.HYPERPARAMS_SAMPLER["guided-dqn"] = sample_guided_madqn_params
    utils.ALGOS["guided-dqn"] = GuidedDQN  # the dict rl_zoo3.train reads its --algo choices from


_register_sampler()


if __name__ == "__main__":  # rl-zoo3's train, with guided-dqn among its algorithms
    from rl_zoo3.train import train as zoo_train

    zoo_train()
