# rl-zoo3 hyperparameters for the heuristic-guided MADQN (sb3_wildfire.guidance.GuidedDQN) on the wildfire env.
#   python -m sb3_wildfire.zoo train --algo guided-dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/paper/guided-dqn.yml
# (rl-zoo3's own `python -m rl_zoo3.train` reads its --algo choices before importing --gym-packages, so it
# does not know guided-dqn; `python -m sb3_wildfire.zoo train` registers it first, then runs rl-zoo3's train.)
# n_envs counts forests, n_timesteps SB3 timesteps (one per drone per step): see sb3_wildfire.zoo.
#
# How this block was tuned: it was not. It is paper/dqn.yml (the paper's random-search optimum: lr 1e-4, gamma
# 0.98, epsilon fixed at 0.15, batch 32, the 512-256 ReLU network) plus the guidance of the `both`
# variant of `sb3-wildfire experiment guidance`: the full-map oracle takes half of the exploratory actions
# and plays 50 demonstration fires into the replay buffer before learning.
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
  guide: 'oracle'
  guide_fraction: 0.5
  demo_fires: 50
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
