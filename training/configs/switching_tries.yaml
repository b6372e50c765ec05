# `switching_overlap.yaml` trained twice in one run (`tries: 2`, training.train._train_tries): try i
# with its own training episodes and torch seed, each with half the 840-s time limit; the try whose
# best/ ranks first on validation (success, then the margin against the validation front) is the
# run. One try of switching_overlap.yaml meets the target on about 60 % of fresh seeds
# (docs/learning/switching.md "The update beside the rollout on switching"), and a failing try shows
# it on validation; two tries take 2 x 302-414 s. Evaluate with --config switching.yaml --option
# saturation=scale.
tries: 2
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
