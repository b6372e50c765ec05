# Randomized `switching` from scratch, switching_wide_gains.yaml's recipe (gSDE, log sigma -1 -> -4,
# 60 s training episodes, the time-and-energy reward, 40 M agent-steps or 14 min, selection by
# the margin on 64 validation episodes) with the position-gain box 0.5-16: base g = 2^1.5,
# gain_range 2^2.5 (g = 2^1.5 * 2^(2.5 a1), a1 in [-1, 1]). The top stays at 16, where the good
# seeds of the 0.25-16 box held their near gain; the bottom is 0.5, not 0.25, where failing
# seeds pushed their far gain (slow but cheap in 60 s episodes). Evaluate with --config
# switching.yaml (200 s episodes).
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
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.8284271247461903, gain_range: 5.656854249492381}
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
