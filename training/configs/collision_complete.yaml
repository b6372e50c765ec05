# Randomized collision-complete behind the safety filter, in the gains space around control3 at the
# complete graph's own gain scale: k = 2.5, position gain 0.06, the barrier at R = 0.75 (as in
# collision_barrier.yaml). On the complete graph the consensus term sums over the 15 other agents,
# so position gains of the issue's grid (>= 1) and of collision_barrier.yaml (0.5) are 10-100x too
# stiff: the filter then brakes most of the time. The reward prices energy and drops the neighbour
# term (as collision_schedule.yaml); selection by the margin against a front dense around the base
# law (select_grid) on 32 validation episodes. Results: docs/learning/collision.md "The complete
# graph's gain scale". Evaluate with --config collision.yaml --scenario collision-complete.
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
  action: {type: gains, law: {type: control3, R: 0.75}, k: 2.5, position_gain: 0.06}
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
select_grid: {k: [2.0, 2.5, 3.0], position_gain: [0.04, 0.06, 0.08], law: {R: [0.5, 0.75]}}
