# The default's env, reward, exploration and update beside the rollout (ppo.overlap,
# training/overlap.py) with 32x32 nets and 3 epochs per update, where the overlapped update takes
# less time than the rollout beside it (docs/learning/fixed.md "The update beside the rollout"): 1
# of 3 runs meets the target, against 3 of 3 with 64x64 nets and 2 epochs (the default's shape).
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  scenario: fixed
  randomize: {q0_range: 10.0, set_shift: 2.0}
  max_cycles: 800
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
ppo:
  net_arch: [32, 32]
  n_epochs: 3
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
  overlap: true
