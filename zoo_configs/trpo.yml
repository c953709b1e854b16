# rl-zoo3 hyperparameters for TRPO (sb3-contrib) with parameter sharing on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo trpo --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/trpo.yml
# n_envs counts forests (the model sees n_envs * n_drones slots, one per drone); n_timesteps counts SB3
# timesteps (one per drone per step); rl-zoo3's --eval-freq/--save-freq count forest-steps and
# --eval-episodes counts drones' episodes (use a multiple of n_drones). See the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: `sb3-wildfire train --algo trpo`'s defaults (the tuned preset,
# sb3_wildfire.hyperparams.trpo_defaults), not tuned on this env: PPO's rollout (128 steps per slot) and critic
# minibatches (batch_size 2,560 at 40 slots), critic learning rate 1e-3 over 10 critic updates, KL target 0.01,
# discount 0.99, GAE 0.95; a separate 512-256 ReLU actor and critic over scaled observations (scale='grid').
sb3_wildfire/Wildfire-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_steps: 128
  batch_size: 2560
  learning_rate: !!float 1e-3
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.01
  n_critic_updates: 10
  policy_kwargs: "dict(net_arch=dict(pi=[512, 256], vf=[512, 256]), activation_fn=nn.ReLU, features_extractor_class=importlib.import_module('sb3_wildfire.torch_layers').ScaledObservation, features_extractor_kwargs=dict(scale='grid'))"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
