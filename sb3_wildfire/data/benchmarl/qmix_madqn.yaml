# BenchMARL's QMIX with the settings on which VDN learns (vdn_tuned.yaml: IQL as MADQN's, the VDN search's best trial),
# its mixer reading the env's own flat state (temperatures up to 100): the control of qmix_unit_state.yaml and
# qmix_pooled_state.yaml, which change the state only.
algorithm: qmix
label: QMIX, MADQN settings

task_config:
  observation_scale: grid
  action_mask: false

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
