# rl-zoo3 hyperparameters for ARS (ars) with parameter sharing on the wildfire env, preset 'tuned'.
# Written by `python -m sb3_wildfire.zoo.configs zoo_configs` from sb3_wildfire.algos.presets: change the preset, then run it.
#   python -m sb3_wildfire.zoo train --algo ars --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ars.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3 timesteps
# (one per drone per step); --eval-freq and --save-freq count forest-steps, --eval-episodes drones' episodes; the
# presets' batch sizes assume the n_envs and n_drones written here. See docs/guides/rl-zoo3.md.
#
# How this block was tuned: it is what `sb3-wildfire train` trains with, default_hyperparams('ars', 'tuned',
# 2000000) of sb3_wildfire.algos.presets at grid 32: the best of 6 trials of `sb3-wildfire tune --algo ars` at
# 100,000 timesteps each. ARS evaluates each of its `2 * n_delta` candidate policies on whole fires (one drone
# episode per slot of the default 40), so a small population gets more updates from a budget; sb3-contrib's ARS
# policy takes no features extractor, so it sees the raw features.
sb3_wildfire/Wildfire-v0:
  n_envs: 1
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_delta: 2
  n_top: 2
  delta_std: 0.05
  learning_rate: 0.009
  n_eval_episodes: 40
  policy_kwargs: "dict(net_arch=[64])"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
