# Randomized `switching` from scratch in the gains space around control2 k = 2, position gain 2:
# `switching_sigma.yaml` (gSDE with the sigma schedule -2 -> -4, 60 s training episodes, 40 M
# agent-steps or 14 min, selection by the margin on 64 validation episodes) with a reward that
# prices what the test counts: no linear distance terms (x0, nbr 0; the log distance to X0 and
# the per-agent success bonus pay for time to eps) and an effort weight of 5 instead of 0.05, so
# that energy is worth about as much as time. Under the old weights the hand-picked gain schedule
# (12.5 s, 1.44e3) and the learned policies (13.4-14.1 s, 3.8-4.1e3) earned the same return on
# validation seeds; under these it earns 4-7 more. Evaluate with --config switching.yaml.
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
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
ppo:
  n_epochs: 4
  overlap: false
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -2.0
  log_std_final: -4.0
