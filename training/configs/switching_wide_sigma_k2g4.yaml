# Randomized `switching` from scratch in the gains space around control2 k = 2, position gain 4
# (a point of the analytic grid): `switching_wide_sigma.yaml` (gSDE, log sigma -1 -> -4 over the
# run, 60 s training episodes, the time-and-energy reward, 40 M agent-steps or 14 min, selection
# by the margin on 64 validation episodes) with the base position gain 4 instead of 2, so the
# gains box (gain_range 4, a in [-1, 1]) spans position gains 1-16 instead of 0.5-8. Runs of
# switching_wide_sigma.yaml that learned the hand schedule's shape held their near gain at the
# box's top (8); with gain_range 8 around gain 2 (0.25-16) half the runs pushed their far gain
# to the bottom (0.25) and left agents short of eps. Evaluate with --config switching.yaml
# (200 s episodes).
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
  action: {type: gains, law: control2, k: 2.0, position_gain: 4.0}
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
