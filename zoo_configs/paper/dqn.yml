# rl-zoo3 hyperparameters for DQN (dqn) with parameter sharing on the wildfire env, preset 'paper'.
# Written by `python -m sb3_wildfire.zoo.configs zoo_configs` from sb3_wildfire.algos.presets: change the preset, then run it.
#   python -m sb3_wildfire.zoo train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/paper/dqn.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3 timesteps
# (one per drone per step); --eval-freq and --save-freq count forest-steps, --eval-episodes drones' episodes; the
# presets' batch sizes assume the n_envs and n_drones written here. See docs/guides/rl-zoo3.md.
#
# How this block was tuned: it is what `sb3-wildfire train` trains with, default_hyperparams('dqn', 'paper',
# 2000000) of sb3_wildfire.algos.presets at grid 32: the paper's random-search optimum with its 512-256 ReLU
# network (`PAPER_DQN_KWARGS`), SB3's defaults for what it does not state, which scores 0.320 +/- 0.023 over 5
# seeds at 300k timesteps.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-4
  gamma: 0.98
  exploration_initial_eps: 0.15
  exploration_final_eps: 0.15
  batch_size: 32
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU)"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
