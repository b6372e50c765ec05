# Randomized `switching` from scratch in the gains space around control2 k = 2, position gain 2:
# `switching_gsde.yaml` (60 s training episodes, 40 M agent-steps or 14 min, selection by the
# margin on 64 validation episodes, effort 0.05, gSDE resampled every 4 steps) with a sigma
# schedule: log sigma of the gSDE noise falls linearly from -2 to -4 over the run (by agent-steps
# or the 14-min limit, whichever ends first) and is not learned. Evaluate with --config
# switching.yaml (200 s episodes).
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.05, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: switching
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.1
  substeps: 5
  max_cycles: 600        # 60 s
  tau_max: 20.0
  eps: 0.05
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -2.0
  log_std_final: -4.0
