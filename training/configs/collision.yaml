# Randomized collision-star (control3's setting: 16 arms, star graph, R = 2, r = 0.2).
# A finer control period and a larger torque bound than the default: the sampled expert
# needs them to respect r (README "Known limit"); "at the target" here means every agent
# within eps of X_0 (agents must stay r apart, so no consensus is asked for).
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
