# rl-zoo3 hyperparameters for ARS with parameter sharing on the wildfire env (our tuned preset).
#   python -m rl_zoo3.train --algo ars --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo \
#       --conf-file zoo_configs/ars.yml
# --gym-packages sb3_wildfire.zoo makes rl-zoo3's ars sb3_wildfire.algos.ars.ARS, which counts one timestep per
# slot-step (sb3-contrib's counts every slot at every step).
# rl-zoo3 trains ARS on one forest whatever n_envs says: n_envs > 1 evaluates the candidates in that many
# processes (sb3-contrib's AsyncEval, on one drone episode each and without the fires' infos), so keep n_envs 1.
# n_timesteps counts SB3 timesteps (one per drone per step); see the module docstring of sb3_wildfire.zoo.
#
# How this block was tuned: the tuned preset of `sb3-wildfire train --algo ars` (sb3_wildfire.algos.presets.ars_defaults): the best of 6
# trials of `sb3-wildfire tune --algo ars` at 100,000 timesteps each.
# Batch sizes assume 8 forests x 5 drones (40 slots): change them with n_envs or n_drones. The network is the
# paper's 512-256 ReLU over observations scaled to order 1 (ScaledObservation, scale='grid', as zoo_configs/dqn.yml)
# but for ARS, whose policy takes no features extractor. tests/test_zoo.py keeps this block equal to the preset.
sb3_wildfire/Wildfire-v0:
  n_envs: 1
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_delta: 2
  n_top: 2
  delta_std: 0.05
  learning_rate: 0.009
  n_eval_episodes: 40
  policy_kwargs: "dict(net_arch=[64])"
  monitor_kwargs: "dict(info_keywords=('score', 'burned_fraction'))"
  env_kwargs:
    grid_size: 32
    n_drones: 5
  vec_env_wrapper: sb3_wildfire.zoo.parameter_sharing
  callback: sb3_wildfire.callbacks.WildfireMetricsCallback
