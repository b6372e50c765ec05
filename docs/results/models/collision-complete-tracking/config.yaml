# written by training.train (seed 1, commit 3ba0672); reload with --config
algo: ppo
bc_episodes: 0
bc_epochs: 20
bc_lr: 0.001
bc_log_std: -3.0
dagger_rounds: 0
dagger_episodes: 16
dagger_epochs: 8
num_envs: 32
timesteps: 20000000
eval_every: 2000000
eval_episodes: 32
eval_stochastic: true
eval_max_cycles: null
time_limit_s: 840.0
tries: 1
threads: 1
select: margin
select_grid:
  k:
  - 2.0
  - 2.5
  position_gain:
  - 0.03
  - 0.04
  law:
    R:
    - 0.5
    - 0.75
env:
  scenario: collision-complete
  randomize:
    q0_range: 6.0
  dt: 0.02
  substeps: 2
  max_cycles: 1500
  tau_max: 50.0
  eps: 2.5
  reward:
    x0: 1.0
    x0_log: 0.5
    own: 0.0
    nbr: 0.0
    effort: 100.0
    collision: 10.0
    success: 2.0
    global_mix: 0.0
  action:
    type: gains
    law:
      type: tracking
      R: 0.75
      v: 2.0
    k: 1.0
    position_gain: 0.75
  safety_filter: true
normalize:
  obs: true
  reward: false
  clip_obs: 10.0
  log_features: null
ppo:
  learning_rate: 0.0003
  lr_schedule: linear
  n_steps: 128
  batch_size: 8192
  n_epochs: 4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  target_kl: 0.02
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch:
  - 64
  - 64
  activation: tanh
  log_std_init: -3.5
  log_std_final: null
  log_std_frac: 1.0
  use_sde: false
  sde_sample_freq: -1
  compile: true
  overlap: false
sac:
  learning_rate: 0.0003
  lr_schedule: linear
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.995
  net_arch:
  - 256
  - 256
  activation: relu
