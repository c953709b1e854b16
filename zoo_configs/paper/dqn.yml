# rl-zoo3 hyperparameters for the shared MADQN on the wildfire env.
#   python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/paper/dqn.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: the paper's random-search optimum (the paper's section II-B: lr 1e-4, gamma 0.98,
# epsilon fixed at 0.15, batch 32) with the paper's 512-256 ReLU network; all other settings are SB3's
# DQN defaults. These are the paper's numbers, not ours: they score 0.320 +/- 0.023 over 5 seeds at 300k timesteps
# (docs/results.md); zoo_configs/dqn.yml is our tuned preset (0.944).
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-4
  gamma: 0.98
  batch_size: 32
  exploration_initial_eps: 0.15
  exploration_final_eps: 0.15
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU)"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
