# Randomized `switching` (control2's setting: the graph switches; the paper's law is control2,
# k = 5, which needs ~107 s here). Gains space around control2 k = 2, position gain 2, as the
# default; a 200 s horizon at dt = 0.1 (control2 cancels M: k dt < 2 holds over the gain range).
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.01, collision: 10.0, success: 2.0, global_mix: 0.0}
  scenario: switching
  randomize: {q0_range: 10.0, set_shift: 2.0}
  dt: 0.1
  substeps: 5
  max_cycles: 2000       # 200 s
  tau_max: 20.0
  eps: 0.05
  action: {type: gains, law: control2, k: 2.0, position_gain: 2.0}
eval_episodes: 8
# Pinned to what this config's README results were trained with (the default moved on):
timesteps: 20000000
select: time
ppo: {n_epochs: 4, overlap: false, log_std_init: -0.5, log_std_final: null, use_sde: false, sde_sample_freq: -1}  # pinned: the default's update and exploration before they changed
