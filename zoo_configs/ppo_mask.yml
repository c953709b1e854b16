# rl-zoo3 hyperparameters for MaskablePPO (sb3-contrib) with parameter sharing on the wildfire env (our tuned preset).
#   python -m sb3_wildfire.zoo train --algo ppo_mask --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ppo_mask.yml
# (rl-zoo3 2.9 has no ppo_mask; `python -m sb3_wildfire.zoo train` registers it, then runs rl-zoo3's train.)
# The parameter-sharing env's action_masks() masks each drone's moves off the grid: MaskablePPO's rollouts and
# rl-zoo3's evaluations (--eval-freq, --optimize: sb3_wildfire.zoo hands them the masks) use them.
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: zoo_configs/ppo.yml (the PPO preset, sb3_wildfire.hyperparams.ppo_defaults, which is
# `sb3-wildfire train --algo ppo-mask`'s default), MAPPO's settings, not tuned on this env: 128 steps per slot,
# 2 minibatches (batch_size 2,560 at 40 slots), 10 epochs, learning rate 5e-4, discount 0.99, GAE 0.95, clip 0.2,
# entropy 0.01; a separate 512-256 ReLU actor and critic over scaled observations (scale='grid').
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
