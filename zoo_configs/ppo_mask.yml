# rl-zoo3 hyperparameters for MaskablePPO (ppo-mask) with parameter sharing on the wildfire env, preset 'tuned'.
# Written by `python -m sb3_wildfire.zoo.configs zoo_configs` from sb3_wildfire.algos.presets: change the preset, then run it.
#   python -m sb3_wildfire.zoo train --algo ppo_mask --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ppo_mask.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3 timesteps
# (one per drone per step); --eval-freq and --save-freq count forest-steps, --eval-episodes drones' episodes; the
# presets' batch sizes assume the n_envs and n_drones written here. See docs/guides/rl-zoo3.md.
#
# How this block was tuned: it is what `sb3-wildfire train` trains with, default_hyperparams('ppo-mask', 'tuned',
# 2000000) of sb3_wildfire.algos.presets at grid 32: the best of 6 trials of `sb3-wildfire tune --algo ppo-mask` at
# 100,000 timesteps each, with a separate actor and critic of the paper's network over the scaled observations.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 2560
  n_epochs: 20
  learning_rate: !!float 2.65e-4
  gamma: 0.95
  gae_lambda: 0.92
  clip_range: 0.1
  ent_coef: 0.0263
  vf_coef: 0.526
  policy_kwargs: "dict(net_arch=dict(pi=[512, 256], vf=[512, 256]), activation_fn=nn.ReLU, features_extractor_class=importlib.import_module('sb3_wildfire.algos.torch_layers').ScaledObservation, features_extractor_kwargs=dict(scale='grid'))"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
