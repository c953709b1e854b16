# The BenchMARL task sb3_wildfire.envs.benchmarl_task.WildfireTask.WILDFIRE: the keywords of
# sb3_wildfire.envs.torchrl_env.WildfireTorchRLEnv (every env keyword of sb3_wildfire.parallel_env may be added).
# The paper's setting: grid 32, 5 drones, calm air, 500 steps at most. BenchMARL's default models are MLPs, so
# the global state (QMIX's mixer, MAPPO's critic) is the flat (3 * 32 * 32,) vector; "grid" gives (3, 32, 32)
# planes, which BenchMARL's Cnn model reads with the task option channels_last: true (laid out 32 x 32 x 3).
scenario: null
grid_size: 32
n_drones: 5
max_cycles: 500
state_format: flat
