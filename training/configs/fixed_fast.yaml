# The previous default (fixed_sequential.yaml: randomized `fixed`, gains around control2
# k = 2, g = 2, gSDE with log sigma -1 -> -4, the time-and-energy reward, the update after each
# rollout) in a faster shape: 32x32 nets and 2 epochs per update instead of 64x64 and 4. End
# to end 2.2-2.4x that default's agent-steps/s with one torch thread, 1.4-1.7x with two
# (docs/learning/throughput.md), but it learns less reliably: 3 of 5 runs meet the
# target, against that default's 11 of 11 (docs/learning/fixed.md "A faster shape").
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  scenario: fixed
  randomize: {q0_range: 10.0, set_shift: 2.0}
  max_cycles: 800
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
ppo:
  overlap: false
  net_arch: [32, 32]
  n_epochs: 2
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
