# BenchMARL's MAPPO with the settings of its search's best trial (mappo_tuned.yaml), its critic reading the forest's
# state as a grid rather than a flat vector: the global state in [0, 1] (each plane over its largest value) laid out
# 32 x 32 x 3 for BenchMARL's Cnn model, one 4 x 4 convolution of stride 4 into 32 channels (ReLU), then one
# hidden layer of 256 (ReLU): the critic of SB3's MAPPO here (sb3_wildfire.algos.mappo.StateCNN). The actor
# is mappo_tuned's MLP over the drone's features.
algorithm: mappo
label: MAPPO tuned, CNN critic

task_config:
  observation_scale: null
  state_format: grid
  state_scale: unit
  channels_last: true

experiment_config:
  lr: 0.0008276957557192278
  gamma: 0.99
  on_policy_collected_frames_per_batch: 1000
  on_policy_minibatch_size: 100
  on_policy_n_minibatch_iters: 45
algorithm_config:
  clip_epsilon: 0.2
  entropy_coef: 0.005790549520265952
  lmbda: 0.9
model_config:
  num_cells:
  - 512
  - 256

critic_model_config:
  name: cnn
  cnn_num_cells: [32]
  cnn_kernel_sizes: 4
  cnn_strides: 4
  cnn_paddings: 0
  cnn_activation_class: torch.nn.ReLU
  mlp_num_cells: [256]
  mlp_activation_class: torch.nn.ReLU
