# The shipped default: behaviour-cloning warm start from the expert, then PPO fine-tuning with
# the value head pre-fitted to the clone's returns, small exploration noise and a linearly
# decaying learning rate (what the prototype lacked: it swung or collapsed without them).
algo: ppo
residual: false
bc_episodes: 32          # expert episodes for the imitation warm start (0 = none)
bc_epochs: 30
bc_lr: 0.001
bc_log_std: -2.0         # exploration noise after cloning (std = e^-2 of the normalized action)
num_envs: 16
timesteps: 1500000       # agent-steps (each of the num_envs x n slots counts); ~8 min here
eval_every: 250000       # agent-steps between validation evaluations
eval_episodes: 16
env:
  scenario: fixed
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.05
  substeps: 5
  max_cycles: 800        # 40 s episodes
  tau_max: 20.0
  eps: 0.05
  reward: {x0: 1.0, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
ppo:
  learning_rate: 0.0003  # decays linearly to 0
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [128, 128]
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  net_arch: [256, 256]
