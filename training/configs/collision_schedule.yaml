# Randomized collision-star (collision-complete: --scenario collision-complete) behind the safety
# filter, in the gains space around a two-regime gain schedule of control3 (control.GainSchedule: k
# = 2 and position gain 0.5 while an agent's own error exceeds 5, k = 2 and gain 0.85 within; the
# barrier at R = 0.75 as in collision_barrier.yaml). Low gains far away save the acceleration that
# the filter's speed limit caps anyway. The reward prices energy (effort 100) and drops the
# neighbour term; selection by the margin against a front over the barrier radius (select_grid) on
# 32 validation episodes. Results (the schedule 2.30 s at 358 N²m²s on the test seeds, within 3 % of
# a dense constant-gain front; learning adds nothing): docs/learning/collision.md "A gain schedule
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
  action:
    type: gains
    law: {type: control3, R: 0.75}
    k: 2.0
    position_gain: 0.85
    schedule: {far_k: 2.0, far_gain: 0.5, threshold: 5.0}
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
select_grid: {k: [2.0, 3.0], position_gain: [0.5, 1.0, 2.0], law: {R: [0.5, 0.75, 1.0]}}
