# rl-zoo3 hyperparameters for PPO with parameter sharing on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo ppo --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ppo.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: these are `sb3-wildfire train --algo ppo`'s defaults (the tuned preset,
# sb3_wildfire.hyperparams.ppo_defaults), MAPPO's settings from Yu et al. (2022, "The Surprising Effectiveness
# of PPO in Cooperative Multi-Agent Games"), not tuned on this env: 128 steps per slot (5,120 transitions per
# rollout at 8 forests x 5 drones = 40 slots), 2 minibatches (batch_size 2,560: change it with n_envs or
# n_drones), 10 epochs, learning rate 5e-4, discount 0.99, GAE 0.95, clip 0.2, entropy 0.01; a separate
# 512-256 ReLU actor and critic over observations scaled to order 1 (ScaledObservation with scale='grid',
# as zoo_configs/dqn.yml). Each forest's monitor file gets the fire's score and burned fraction.
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 128
  batch_size: 2560
  n_epochs: 10
  learning_rate: !!float 5e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=dict(pi=[512, 256], vf=[512, 256]), activation_fn=nn.ReLU, features_extractor_class=importlib.import_module('sb3_wildfire.torch_layers').ScaledObservation, features_extractor_kwargs=dict(scale='grid'))"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
