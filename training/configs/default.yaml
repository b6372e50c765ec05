# The shipped default (randomized `fixed`): imitation warm start, then PPO fine-tuning.
# 1. behaviour cloning of the paper's expert (control1, k = 1) on normalized actions, with the
#    action error weighted relative to the expert's torque (the end game needs precision where
#    the torque is tiny) and the value head fitted to the demonstrations' returns;
# 2. three DAgger rounds (the clone's own states labelled by the expert) against compounding error;
# 3. PPO with a small, linearly decaying learning rate, a KL stop and small exploration noise
#    (the prototype's naive fine-tuning collapsed without them), reward with a log-distance
#    precision term and a success bonus; the checkpoint is selected on validation seeds.
algo: ppo
residual: false
bc_episodes: 32          # expert episodes for the imitation warm start (0 = no warm start)
bc_epochs: 20
bc_lr: 0.001
bc_log_std: -3.0         # exploration noise after cloning (std e^-3 = 0.05 of the normalized action)
dagger_rounds: 3
dagger_episodes: 16
dagger_epochs: 8
num_envs: 16
timesteps: 2000000       # agent-steps (each of the num_envs x n slots counts)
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
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
ppo:
  learning_rate: 0.00003 # decays linearly to 0
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.05
  target_kl: 0.01
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [256, 256]
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  net_arch: [256, 256]
