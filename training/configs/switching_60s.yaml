# As switching.yaml, but trained on 60 s episodes (600 steps): the 200 s episodes are mostly
# the hold at X0, which the return then weighs most. Evaluate with --config switching.yaml (200 s).
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: switching
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.1
  substeps: 5
  max_cycles: 600        # 60 s
  tau_max: 20.0
  eps: 0.05
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
eval_episodes: 8
timesteps: 15000000
time_limit_s: 600
# Pinned to what this config's README results were trained with (the default moved on):
select: time
ppo: {n_epochs: 4, overlap: false, log_std_init: -0.5, log_std_final: null, use_sde: false, sde_sample_freq: -1}  # pinned: the default's update and exploration before they changed
