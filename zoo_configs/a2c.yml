# rl-zoo3 hyperparameters for A2C with parameter sharing on the wildfire env.
#   python -m rl_zoo3.train --algo a2c --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/a2c.yml
# Units of n_envs, n_timesteps and the frequencies: see zoo_configs/dqn.yml.
#
# How this block was tuned: not tuned; SB3's A2C defaults (n_steps 5, RMSprop, lr 7e-4) with the paper's
# 512-256 ReLU network and gamma 0.98 as the paper's DQN.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  gamma: 0.98
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU)"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
