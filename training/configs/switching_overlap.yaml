# `switching_scale.yaml` (gains around control2 k = 2, position gain 2 in a box of 0.25-16, gSDE
# with log sigma -1 -> -4, the time-and-energy reward, 60 s training episodes, the torque scaled
# into the box) with the fixed default's update: 2 epochs, the update beside the rollout
# (ppo.overlap, training/overlap.py). 40 M agent-steps in 302-414 s, where the sequential
# switching_scale.yaml stopped at its 14-min limit at 31-38 M; 10 of 13 (seed, test set) pairs of 10
# runs meet the target, 4 of 7 fresh seeds; 80 M agent-steps did worse (docs/learning/switching.md
# "The update beside the rollout on switching"). Evaluate with --config switching.yaml --option
# saturation=scale.
timesteps: 40000000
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
  n_epochs: 2
  overlap: true
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
