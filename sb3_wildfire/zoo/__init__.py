"""rl-zoo3 glue: the parameter-sharing ``vec_env_wrapper``, MADQN hyperparameter samplers, and rl-zoo3's scripts.

``python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo
--conf-file zoo_configs/dqn.yml`` trains the shared MADQN with our tuned preset (``zoo_configs/paper/``
holds the paper's settings): the YAML's ``vec_env_wrapper`` is :func:`parameter_sharing`, which replaces
rl-zoo3's vector env of ``n_envs`` joint-control forests by a :class:`ParameterSharingVecEnv` of
``n_envs`` forests, one slot per drone.

What rl-zoo3's numbers then mean:

- ``n_envs`` (YAML) is the number of forests; the model sees ``n_envs * n_drones`` slots.
- ``n_timesteps`` (YAML) and ``-n`` count SB3 timesteps: one per drone per step.
- ``--eval-freq`` and ``--save-freq`` are divided by ``n_envs`` by rl-zoo3 and counted in vector steps,
  so they count *forest-steps*: ``--eval-freq 10000`` evaluates every 10,000 / ``n_envs`` vector steps,
  that is every 10,000 * ``n_drones`` timesteps.
- ``--eval-episodes K`` counts drones' episodes (SB3's ``evaluate_policy``); with rl-zoo3's single
  evaluation forest that is ``K / n_drones`` fires, so use a multiple of ``n_drones``. The reported reward
  is a drone's return (``--optimize``'s is the score of ``ceil(K / n_drones)`` fires). For the score over
  whole fires use ``sb3-wildfire evaluate`` on the saved model.
- The monitor files (``0.monitor.csv``, ...) hold one row per fire of each training forest: the team's
  return, the fire's length and, with the YAML's ``monitor_kwargs``, its score and burned fraction.

rl-zoo3's other scripts, on a run's folder:

- ``python -m rl_zoo3.enjoy --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo -f
  logs`` plays the model on one forest (``--n-envs`` forests), printing each forest as text unless
  ``--no-render``; its "Episode Reward" is drone 0's return (rl-zoo3 reads the first slot).
- ``record_video`` and ``push_to_hub`` have no ``--gym-packages`` option, so run them through this
  module, which registers the env (and ``guided-dqn``) and then runs rl-zoo3's own script (``enjoy`` too:
  ``python -m sb3_wildfire.zoo enjoy ...``). rl-zoo3 reads a run folder's ``config.yml`` and ``args.yml``
  with ``yaml.UnsafeLoader`` and its model with ``DQN.load``, which run code a crafted folder holds; this
  module runs these three scripts with a loader of plain data and with
  :func:`~sb3_wildfire.runs.model_files.load_model`'s checks instead, and refuses a folder that fails them in one line:
  ``python -m sb3_wildfire.zoo record_video --algo dqn --env sb3_wildfire/Wildfire-v0 -f logs -n 500``
  writes ``logs/dqn/<run>/videos/*.mp4`` (the ``zoo`` extra installs moviepy); ``python -m
  sb3_wildfire.zoo push_to_hub ... -orga ORG`` evaluates, records, writes rl-zoo3's model card and uploads.

Every algorithm of :data:`~sb3_wildfire.algos.ALGORITHMS` that trains on the parameter-sharing env is in
rl-zoo3 once this module is imported, under rl-zoo3's name (:data:`ZOO_NAMES`: ``ppo_lstm`` for ``ppo-lstm``,
``ppo_mask`` for ``ppo-mask``), each with its YAML in ``zoo_configs/`` holding its tuned preset. ``ars`` becomes
:class:`sb3_wildfire.algos.ars.ARS`, which counts one timestep per slot-step. ``guided-dqn``, ``guided-qrdqn`` and
``ppo_mask`` are not rl-zoo3's, and its command reads its ``--algo`` choices before it imports
``--gym-packages``, so run them through this module, which registers first::

    python -m sb3_wildfire.zoo train --algo ppo_mask --env sb3_wildfire/Wildfire-v0 \
        --gym-packages sb3_wildfire.zoo --conf-file zoo_configs/ppo_mask.yml

Importing this module also changes, for the whole process:

- ``--optimize`` samples each algorithm's hyperparameters with the registry's sampler
  (:func:`sb3_wildfire.algos.presets.sample_tuned_madqn_params` for DQN and QR-DQN,
  :func:`~sb3_wildfire.algos.presets.sample_ppo_params`, ...) instead of rl-zoo3's, which replace ``net_arch``:
  the samplers get the slots (rl-zoo3's ``n_envs`` times the YAML's ``n_drones``) and their ``policy_kwargs``
  are merged over the YAML's, so the observation scaling stays;
- ``--optimize`` maximises the mean **score** of whole fires (:class:`TrialScoreCallback`), not a drone's return;
- rl-zoo3's evaluations during training (``--eval-freq``) hand MaskablePPO the env's action masks.

The paper's own search is ``sb3-wildfire tune --preset paper``.
"""

from __future__ import annotations

from sb3_wildfire.zoo.optimize import ZOO_NAMES, TrialScoreCallback, register_with_rl_zoo3, zoo_name
from sb3_wildfire.zoo.scripts import SCRIPTS, config_file, main
from sb3_wildfire.zoo.vec_env import ParameterSharingVecEnv, TeamDones, parameter_sharing

__all__ = [
    "SCRIPTS",
    "ZOO_NAMES",
    "ParameterSharingVecEnv",
    "TeamDones",
    "TrialScoreCallback",
    "config_file",
    "main",
    "parameter_sharing",
    "zoo_name",
]

register_with_rl_zoo3()  # process-wide: rl-zoo3 (when installed) learns our algorithms, samplers and evaluations
