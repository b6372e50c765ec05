# written by training.train (seed 14, commit 126bf73; try 1 of 2); reload with --config
algo: ppo
bc_episodes: 0
bc_epochs: 20
bc_lr: 0.001
bc_log_std: -3.0
dagger_rounds: 0
dagger_episodes: 16
dagger_epochs: 8
num_envs: 64
timesteps: 40000000
eval_every: 2000000
eval_episodes: 64
eval_stochastic: true
eval_max_cycles: null
time_limit_s: 840.0
tries: 2
threads: 1
select: margin
env:
  scenario: switching
  randomize:
    q0_range: 10.0
    set_shift: 2.0
  dt: 0.1
  substeps: 5
  max_cycles: 600
  tau_max: 20.0
  eps: 0.05
  reward:
    x0: 0.0
    x0_log: 0.5
    own: 0.0
    nbr: 0.0
    effort: 5.0
    collision: 10.0
    success: 2.0
    global_mix: 0.0
  action:
    type: gains
    law: control2
    k: 2.0
    position_gain: 2.0
    gain_range: 8.0
  saturation: scale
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
  n_epochs: 2
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  target_kl: null
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch:
  - 64
  - 64
  activation: tanh
  log_std_init: -1.0
  log_std_final: -4.0
  log_std_frac: 1.0
  use_sde: true
  sde_sample_freq: 4
  compile: true
  overlap: true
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
