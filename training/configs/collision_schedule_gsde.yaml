# collision_schedule.yaml (gains around a two-regime gain schedule of control3 behind the safety
# filter, the energy-paying reward, selection against the front over the barrier radius) with
# switching's exploration: gSDE (sde_sample_freq 4) with log sigma falling from -1 to -4 over
# the run; the KL stop kept. Evaluate with --config collision.yaml.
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
  log_std_init: -1.0
  log_std_final: -4.0
  use_sde: true
  sde_sample_freq: 4
timesteps: 20000000
eval_episodes: 32
select: margin
select_grid: {k: [2.0, 3.0], position_gain: [0.5, 1.0, 2.0], law: {R: [0.5, 0.75, 1.0]}}
