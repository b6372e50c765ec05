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
env:
  action: torque
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
normalize: {obs: false}   # the clone is fitted on raw observations
ppo:
  overlap: false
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
  log_std_final: null
  use_sde: false
  sde_sample_freq: -1
# Pinned to what this config's README results were trained with (the default moved on):
eval_episodes: 16
select: time
