# Randomized collision-star (control3's setting: 16 arms, star graph, R = 2, r = 0.2), trained
# with the safety filter in the loop (docs/safety.md): every proposal, learned or analytic, is
# corrected before it is applied, so the policy learns what the filter lets through. The
# collision training config of issue 13: dt 0.02, tau_max 50. "At the target" here means every
# agent within eps of X_0 (agents must stay r apart, so no consensus is asked for).
# collision-complete: the same file with --scenario collision-complete.
num_envs: 8
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: collision-star
  randomize: {q0_range: 6.0}
  dt: 0.02
  substeps: 2
  max_cycles: 1500       # 30 s
  tau_max: 50.0
  eps: 2.5
  action: {type: gains}  # control3's own gains (k, position gain) per agent
  safety_filter: true
# Pinned to what this config's README results were trained with (the default moved on):
timesteps: 20000000
eval_episodes: 16
select: time
ppo: {n_epochs: 4, overlap: false, log_std_init: -0.5, log_std_final: null, use_sde: false, sde_sample_freq: -1}  # pinned: the default's update and exploration before they changed
