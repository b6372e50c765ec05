# Randomized `switching` from scratch, switching_wide_gains.yaml's recipe (gains box 0.25-16, gSDE,
# log sigma -1 -> -4, 60 s training episodes, the time-and-energy reward, 40 M agent-steps or
# 14 min, selection by the margin on 64 validation episodes) with a divergence penalty: the
# step a state diverges (the episode terminates) costs 10 per second of the episode left
# (reward.diverged), above the largest per-second cost of the other terms (about 14 at the
# box's corners far away, 4-5 typically). Without it, diverging early in a far-away episode
# ends a negative return: policies of failing seeds diverged in 2-3 of 64 200 s validation
# episodes (corner gains at t = 0, velocities above 100 rad/s within 3 steps), their other
# failures slow (within 0.25 of X0 at 200 s). Evaluate with --config switching.yaml (200 s).
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0, diverged: 10.0}
  scenario: switching
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.1
  substeps: 5
  max_cycles: 600        # 60 s
  tau_max: 20.0
  eps: 0.05
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0, gain_range: 8.0}
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
