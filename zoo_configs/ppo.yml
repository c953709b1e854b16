# rl-zoo3 hyperparameters for PPO with parameter sharing on the wildfire env.
#   python -m rl_zoo3.train --algo ppo --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ppo.yml
# Units of n_envs, n_timesteps and the frequencies: see zoo_configs/dqn.yml.
#
# How this block was tuned: not tuned; SB3's PPO defaults with the paper's 512-256 ReLU network (separate
# policy and value networks of that shape), n_steps lowered to 256 so that a rollout (256 steps x 40
# slots = 10,240 transitions) stays near SB3's default rollout size, gamma 0.98 as the paper's DQN.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 256
  batch_size: 256
  gamma: 0.98
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU)"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
