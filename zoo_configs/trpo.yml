# rl-zoo3 hyperparameters for TRPO (sb3-contrib) with parameter sharing on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo trpo --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/trpo.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: the tuned preset of `sb3-wildfire train --algo trpo` (sb3_wildfire.algos.presets.trpo_defaults): the best of 6
# trials of `sb3-wildfire tune --algo trpo` at 100,000 timesteps each.
# Batch sizes assume 8 forests x 5 drones (40 slots): change them with n_envs or n_drones. The network is the
# paper's 512-256 ReLU over observations scaled to order 1 (ScaledObservation, scale='grid', as zoo_configs/dqn.yml)
# but for ARS, whose policy takes no features extractor. tests/test_zoo.py keeps this block equal to the preset.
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
