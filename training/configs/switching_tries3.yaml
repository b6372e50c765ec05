# `switching_tries.yaml` with three tries (`tries: 3`, training.train._train_tries): each try has a
# third of the 840-s time limit (280 s against 420 s; under a time limit the sigma schedule follows
# the clock, so each try still ends at log sigma -4). Two tries met the target on 7 of 8 fresh seeds
# (docs/learning/switching.md "Two tries in one run"); this trades each try's length for a third
# start, tried once on a slow machine (docs/learning/switching.md "Three tries"). Evaluate with
# --config switching.yaml --option saturation=scale.
tries: 3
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
