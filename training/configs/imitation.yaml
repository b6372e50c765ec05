# The previous default, on raw torques: behaviour cloning of the paper's expert (control1,
# k = 1), three DAgger rounds, then PPO fine-tuning with a small decaying learning rate, a KL
# stop and small exploration noise (issue 14: PPO still erodes the clone; the checkpoint is
# selected on validation seeds). 256x256 nets, 16 envs.
bc_episodes: 32
bc_log_std: -3.0
dagger_rounds: 3
num_envs: 16
timesteps: 2000000
time_limit_s: null
eval_every: 250000
env: {action: torque}
normalize: {obs: false}   # the clone is fitted on raw observations
ppo:
  learning_rate: 0.00003
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 0.99
  clip_range: 0.05
  target_kl: 0.01
  net_arch: [256, 256]
  activation: relu
  log_std_init: -3.0
