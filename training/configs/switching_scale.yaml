# Randomized `switching` from scratch, `switching_wide_gains.yaml` (gains around control2 k = 2,
# position gain 2 in a box of 0.25-16, gSDE with log sigma -1 -> -4, the time-and-energy reward, 60
# s training episodes) with `saturation: scale`: a torque outside the box is scaled onto it per
# agent, its direction kept, instead of clipped per joint. The failing seeds of
# switching_wide_gains.yaml diverge on a few starts where corner gains at t = 0 saturate the arm;
# offline the same models under scaling diverge on none (docs/learning/switching.md "Saturation").
# Evaluate with --config switching.yaml --option saturation=scale (200 s episodes).
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: switching
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.1
  substeps: 5
  max_cycles: 600        # 60 s
  tau_max: 20.0
  eps: 0.05
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0, gain_range: 8.0}
  saturation: scale
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
