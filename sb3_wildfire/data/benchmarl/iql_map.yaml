# BenchMARL's IQL configured as the tuned SB3 MADQN (iql_madqn.yaml), over the map observation
# "egocentric_targets" (9 x 9 windows of the fire around each drone at 1, 4 and 16 cells a pixel, with the
# coordinated targets) beside the drone's features, without the help flag: the SB3 map model's input
# (docs/results/map-learners.md). Its network is the SB3 MapExtractor's: one 3 x 3 convolution of stride 3
# into 16 channels (ReLU) over the map, flattened beside the scaled features, then the paper's 512-256 ReLU
# head, here as BenchMARL's Cnn model (which reads images as H x W x planes: the task's channels_last).
algorithm: iql
label: IQL as MADQN, map

task_config:
  observation: egocentric_targets
  help_feature: false
  observation_scale: grid
  action_mask: false
  channels_last: true

algorithm_config:
  delay_value: true
  loss_function: smooth_l1

model_config:
  name: cnn
  cnn_num_cells: [16]
  cnn_kernel_sizes: 3
  cnn_strides: 3
  cnn_paddings: 0
  cnn_activation_class: torch.nn.ReLU
  mlp_num_cells: [512, 256]
  mlp_activation_class: torch.nn.ReLU

experiment_config:
  share_policy_params: true
  gamma: 0.9
  lr: !!float 2e-4
  adam_eps: !!float 1e-8                 # torch's Adam default, which SB3's DQN keeps
  clip_grad_norm: true
  clip_grad_val: 10                      # SB3's DQN max_grad_norm
  # SB3: one gradient step per vector step of 8 forests x 5 drones (train_freq 1, gradient_steps 1), so one
  # optimizer step per 8 frames, 3,750 in 30,000 frames
  off_policy_n_envs_per_worker: 8
  off_policy_collected_frames_per_batch: 8
  off_policy_n_optimizer_steps: 1
  # SB3's batch of 512 drone transitions: 102 frames of 5 drones each (510 transitions)
  off_policy_train_batch_size: 102
  # SB3's learning_starts of 100 timesteps: its first 3 vector steps (120 timesteps, 24 frames) act at random
  off_policy_init_random_frames: 20
  # SB3's target_update_interval of 20,000 timesteps: every 500 vector steps, a hard copy (tau 1)
  soft_target_update: false
  hard_target_update_frequency: 500
  # SB3's epsilon: linear from 1 to 0.05 over 150,000 timesteps (30,000 frames), then 0.05
  exploration_eps_init: 1.0
  exploration_eps_end: 0.05
  exploration_anneal_frames: 30000
