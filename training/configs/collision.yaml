# Randomized collision-star (control3's setting: 16 arms, star graph, R = 2, r = 0.2), trained
# with the safety filter in the loop (docs/safety.md): every proposal, learned or analytic, is
# corrected before it is applied, so the policy learns what the filter lets through. The
# collision training config of issue 13: dt 0.02, tau_max 50. "At the target" here means every
# agent within eps of X_0 (agents must stay r apart, so no consensus is asked for).
# collision-complete: the same file with --scenario collision-complete.
num_envs: 8
env:
  scenario: collision-star
  randomize: {q0_range: 6.0}
  dt: 0.02
  substeps: 2
  max_cycles: 1500       # 30 s
  tau_max: 50.0
  eps: 2.5
  action: {type: gains}  # control3's own gains (k, position gain) per agent
  safety_filter: true
