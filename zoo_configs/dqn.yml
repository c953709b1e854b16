# rl-zoo3 hyperparameters for the shared MADQN on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/dqn.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: these are `sb3-wildfire train --algo dqn`'s defaults (the tuned preset,
# sb3_wildfire.algos.presets.tuned_dqn_kwargs(400_000); docs/results.md): the paper's 512-256 ReLU network;
# discount 0.90; one gradient step of batch 512 per vector step at learning rate 2e-4 (version 0.2 took four
# of batch 128 at 1e-4: the same samples, fewer and larger steps); the target network copied every 20,000
# timesteps; epsilon decaying from 1.0 to 0.05 over the first 150,000 timesteps (exploration_fraction is
# 150,000 / n_timesteps: change both together); observations scaled to order 1 (ScaledObservation with
# scale='grid': offsets and distances in units of half the grid, at the env's grid size). Each forest's
# monitor file gets the fire's score and burned fraction. The paper's own settings are zoo_configs/paper/dqn.yml.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 4e5
  policy: 'MlpPolicy'
  learning_rate: !!float 2e-4
  gamma: 0.9
  batch_size: 512
  buffer_size: 1000000
  learning_starts: 100
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 20000
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.375
  policy_kwargs: "dict(net_arch=[512, 256], activation_fn=nn.ReLU, features_extractor_class=importlib.import_module('sb3_wildfire.algos.torch_layers').ScaledObservation, features_extractor_kwargs=dict(scale='grid'))"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
