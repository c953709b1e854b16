# rl-zoo3 hyperparameters for ARS with parameter sharing on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo ars --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ars.yml
# --gym-packages sb3_wildfire.zoo makes rl-zoo3's ars sb3_wildfire.ars.ARS, which counts one timestep per
# slot-step (sb3-contrib's counts every slot at every step).
# rl-zoo3 trains ARS on one forest whatever n_envs says: n_envs > 1 evaluates the candidates in that many
# processes (sb3-contrib's AsyncEval, on one drone episode each and without the fires' infos), so keep n_envs 1.
# n_timesteps counts SB3 timesteps (one per drone per step); see the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: `sb3-wildfire train --algo ars`'s defaults (the tuned preset,
# sb3_wildfire.hyperparams.ars_defaults), not tuned on this env: 4 directions, the best 2 kept, exploration
# noise 0.05, learning rate 0.02, each candidate scored on 40 drone episodes (8 fires of the forest's 5 drones),
# a 64-unit network on the raw features (sb3-contrib's ARS policy takes no features extractor).
sb3_wildfire/Wildfire-v0:
  n_envs: 1
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_delta: 4
  n_top: 2
  delta_std: 0.05
  learning_rate: 0.02
  n_eval_episodes: 40
  policy_kwargs: "dict(net_arch=[64])"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
