# rl-zoo3 hyperparameters for TRPO (trpo) with parameter sharing on the wildfire env, preset 'tuned'.
# Written by `python -m sb3_wildfire.zoo.configs zoo_configs` from sb3_wildfire.algos.presets: change the preset, then run it.
#   python -m sb3_wildfire.zoo train --algo trpo --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/trpo.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3 timesteps
# (one per drone per step); --eval-freq and --save-freq count forest-steps, --eval-episodes drones' episodes; the
# presets' batch sizes assume the n_envs and n_drones written here. See docs/guides/rl-zoo3.md.
#
# How this block was tuned: it is what `sb3-wildfire train` trains with, default_hyperparams('trpo', 'tuned',
# 2000000) of sb3_wildfire.algos.presets at grid 32: the best of 6 trials of `sb3-wildfire tune --algo trpo` at
# 100,000 timesteps each, one network of the paper's shape shared by actor and critic, over the scaled
# observations.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 32
  batch_size: 1280
  learning_rate: !!float 2.9e-3
  gamma: 0.9
  gae_lambda: 0.98
  target_kl: 0.05
  n_critic_updates: 10
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU, features_extractor_class=importlib.import_module('sb3_wildfire.algos.torch_layers').ScaledObservation, features_extractor_kwargs=dict(scale='grid'))"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
