# gSDE on randomized `fixed` (the README's one-seed ablation): the default of its day (20 M
# agent-steps, 16 validation episodes, selection by time, effort weight 0.01) with
# state-dependent exploration, resampled every 4 steps, from log sigma -2.
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
timesteps: 20000000
eval_episodes: 16
select: time
ppo: {n_epochs: 4, overlap: false, use_sde: true, sde_sample_freq: 4, log_std_init: -2.0, log_std_final: null}
