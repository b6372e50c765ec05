# The shipped default (randomized `fixed`): PPO from scratch in the "gains" action space.
# Each agent's action schedules its own gains of the model-based law control2 around
# k0 = 2, position gain g0 = 2 (k = 2·3^a0, g = 2·4^a1; a = 0 is control2 k = 2, g = 2, a point
# of the analytic front), so exploration noise moves gains, not torques, and precision comes
# from the law. Fast shape (issue 14): 64x64 tanh nets, 64 envs x 8 agents, n_steps 128,
# batch 8192, 2 epochs, the update of each rollout in a second thread beside the next rollout
# (ppo.overlap, training/overlap.py: each rollout collected by the policy one update behind);
# observation normalization saved with the model; gamma 0.995 (a ~10 s horizon of a 40 s
# episode); deterministic and stochastic validation at every eval step.
# Exploration: gSDE (noise resampled every 4 steps) whose log sigma falls from -1 to -4 over the
# run, wide enough at the start to find gain schedules and fine at the end. Reward: time and
# energy only (x0_log, success, effort 5; no linear distance terms), the two axes of the
# analytic front. Selection by the margin against that front on 64 validation episodes,
# 80 M agent-steps (11-12 min on two cores) or 14 min. The rollout's forward passes and the update run through
# torch.compile (ppo.compile; needs a C++ compiler; 1.23x end to end with one thread). The
# previous default (4 epochs, the update after each rollout) is
# training/configs/fixed_sequential.yaml; the one before it (plain Gaussian, learned sigma,
# the distance-and-effort reward) training/configs/fixed_gains.yaml.
algo: ppo
bc_episodes: 0
dagger_rounds: 0
num_envs: 64
timesteps: 80000000      # agent-steps (each of the num_envs x n slots counts)
time_limit_s: 840        # stop cleanly after 14 min of training (the 15-minute budget)
eval_every: 2000000      # agent-steps between validation evaluations
eval_episodes: 64
select: margin           # success, then the margin against the front on the same seeds
eval_stochastic: true
env:
  scenario: fixed
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.05
  substeps: 5
  max_cycles: 800        # 40 s episodes
  tau_max: 20.0
  eps: 0.05
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
normalize: {obs: true, reward: false, clip_obs: 10.0}
ppo:
  learning_rate: 0.0003  # decays linearly to 0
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
  net_arch: [64, 64]
  activation: tanh
  log_std_init: -1.0     # gSDE's log sigma at the start ...
  log_std_final: -4.0    # ... falling linearly to this by the end (not learned)
  use_sde: true
  sde_sample_freq: 4
  compile: true          # torch.compile the rollout forward and the update (needs g++)
  overlap: true          # the update beside the next rollout: two cores, one update of lag
sac:
  learning_rate: 0.0003
  buffer_size: 1000000
  batch_size: 1024
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.995
  net_arch: [256, 256]
  activation: relu
