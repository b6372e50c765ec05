# Randomized collision-complete behind the safety filter, in the gains space around our
# speed-tracking law (control.SpeedTracking, "tracking") at low gains: a velocity command toward the
# own set of gain 0.75, capped at speed 2, tracked with k = 1, control3's avoidance at R = 0.75.
# Chosen on 32 validation episodes as the largest margin of a scan of k x g x v against control3's
# front at the complete graph's gain scale (python -m training.scan, docs/learning/collision.md "A
# low-gain tracking law on the complete graph"). The tracking law ignores the graph; on the complete
# graph control3's consensus sums over 15 neighbours, so its cheap front points are at position
# gains 0.02-0.08. Otherwise collision_tracking.yaml's recipe (low sigma, a reward that prices
# energy, no neighbour term), selected by the margin against the control3 points that limit the law
# on validation (select_grid). Evaluate with --config collision.yaml --scenario collision-complete.
num_envs: 32
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 100.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: collision-complete
  randomize: {q0_range: 6.0}
  dt: 0.02
  substeps: 2
  max_cycles: 1500       # 30 s
  tau_max: 50.0
  eps: 2.5
  action: {type: gains, law: {type: tracking, R: 0.75, v: 2.0}, k: 1.0, position_gain: 0.75}
  safety_filter: true
ppo:
  n_epochs: 4
  overlap: false
  target_kl: 0.02
  log_std_init: -3.5
  log_std_final: null
  use_sde: false
  sde_sample_freq: -1
timesteps: 20000000
eval_episodes: 32
select: margin
select_grid: {k: [2.0, 2.5], position_gain: [0.03, 0.04], law: {R: [0.5, 0.75]}}
