# BenchMARL's QMIX with the settings on which VDN learns (vdn_tuned.yaml: IQL as MADQN's, the VDN search's best trial),
# with the global state in [0, 1] (qmix_unit_state.yaml) and average-pooled from 3 x 32 x 32 to 3 x 8 x 8 (192
# numbers, against 3,072), so its mixer's hypernetworks read a small map of the fire.
algorithm: qmix
label: QMIX, MADQN settings, state pooled 8 x 8

task_config:
  observation_scale: grid
  action_mask: false
  state_format: grid
  state_scale: unit
  state_size: 8

experiment_config:
  share_policy_params: true
  gamma: 0.9
  lr: 0.0002
  adam_eps: 1.0e-08
  clip_grad_norm: true
  clip_grad_val: 10
  off_policy_n_envs_per_worker: 8
  off_policy_collected_frames_per_batch: 8
  off_policy_n_optimizer_steps: 1
  off_policy_train_batch_size: 102
  off_policy_init_random_frames: 20
  soft_target_update: false
  hard_target_update_frequency: 500
  exploration_eps_init: 1.0
  exploration_eps_end: 0.05
  exploration_anneal_frames: 20000
algorithm_config:
  delay_value: true
  loss_function: smooth_l1
model_config:
  num_cells:
  - 512
  - 256
  activation_class: torch.nn.ReLU
