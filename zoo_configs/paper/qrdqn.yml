# rl-zoo3 hyperparameters for QR-DQN (sb3-contrib) with parameter sharing on the wildfire env.
#   python -m rl_zoo3.train --algo qrdqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/paper/qrdqn.yml
# Units of n_envs, n_timesteps and the frequencies: see zoo_configs/paper/dqn.yml.
#
# How this block was tuned: not tuned; the paper's DQN settings (lr 1e-4, gamma 0.98, fixed epsilon
# 0.15, batch 32, 512-256 network) carried over so that the comparison with DQN changes only the
# algorithm; 25 quantiles (sb3-contrib's default, 200, makes each gradient step ~50x dearer on a CPU:
# see QRDQN_N_QUANTILES in sb3_wildfire/runs/train.py); SB3-contrib defaults otherwise.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-4
  gamma: 0.98
  batch_size: 32
  exploration_initial_eps: 0.15
  exploration_final_eps: 0.15
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU, n_quantiles=25)"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
