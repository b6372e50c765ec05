# Randomized collision-star behind the safety filter, in the gains space around our speed-tracking
# law (control.SpeedTracking, "tracking": control3's avoidance at R = 0.75 with its set and
# consensus terms replaced by a velocity command toward the own set, gain 2, capped at speed 2.4,
# tracked with k = 2). The filter caps every agent at v_max = 2 rad/s; control3's proportional pull
# reaches that speed only far from the set, the tracking law until it is near. Otherwise
# collision_schedule.yaml's recipe (low sigma, a reward that prices energy, no neighbour term),
# selected by the margin against a control3 front around the dense front's limiting points
# (select_grid) on 32 validation episodes. Results: docs/learning/collision.md "A speed-tracking law
# behind the filter". Evaluate with --config collision.yaml.
num_envs: 32
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 100.0, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: collision-star
  randomize: {q0_range: 6.0}
  dt: 0.02
  substeps: 2
  max_cycles: 1500       # 30 s
  tau_max: 50.0
  eps: 2.5
  action: {type: gains, law: {type: tracking, R: 0.75, v: 2.4}, k: 2.0, position_gain: 2.0}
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
select_grid: {k: [1.5, 2.5], position_gain: [0.35, 0.5, 0.7], law: {R: [0.5, 0.75]}}
