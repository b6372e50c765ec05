# Randomized collision-star (collision-complete: --scenario collision-complete) behind the safety
# filter, in the gains space around control3 with a shorter barrier: R = 0.75 in the law's
# avoidance term (the scenario's R = 2 stays the filter's and the observation's sensing radius),
# k = 2, position gain 0.5. Behind the filter the barrier is not what keeps agents apart, and at
# R = 2 its repulsion holds 16 agents off the eps = 2.5 ball around X_0: on 64 validation seeds
# this base law reaches eps in 2.70 s at 183 N²m²s on the star (control3 k=1 g=1 at R = 2:
# 4.67 s, 977) and in 2.76 s at 1.19e4 on the complete graph (3.74 s, 1.89e4). The recipe is
# collision.yaml's low-noise one (32 envs, target_kl 0.02, log sigma0 -3.5), 20 M agent-steps,
# selection by the margin against the issue's front (k x position gain at R = 2) on 32
# validation episodes. Evaluate with --config collision.yaml.
num_envs: 32
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: collision-star
  randomize: {q0_range: 6.0}
  dt: 0.02
  substeps: 2
  max_cycles: 1500       # 30 s
  tau_max: 50.0
  eps: 2.5
  action: {type: gains, law: {type: control3, R: 0.75}, k: 2.0, position_gain: 0.5}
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
