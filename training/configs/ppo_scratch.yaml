# Raw-torque PPO from scratch (the README's ablation), in the fast shape of the default.
env:
  action: torque
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
ppo: {n_epochs: 4, overlap: false, log_std_init: 0.0, log_std_final: null, use_sde: false, sde_sample_freq: -1}
# Pinned to what this config's README results were trained with (the default moved on):
timesteps: 20000000
eval_episodes: 16
select: time
