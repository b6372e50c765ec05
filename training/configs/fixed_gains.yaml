# The shipped default until it became the wide-σ recipe (commit 34d72ab's default.yaml): PPO from
# scratch in the gains space around control2 k = 2, position gain 2 with a plain Gaussian policy
# (log σ starts at -0.5 and is learned) and the distance-and-effort reward (effort 0.05). The
# `fixed-gains-s*` runs of docs/learning/fixed.md and the shipped model
# docs/results/models/fixed-gains/ came from it; the default now learns schedules that this one does
# not (docs/learning/fixed.md "A wide σ start").
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.05, collision: 10.0, success: 2.0, global_mix: 0.0}
ppo:
  n_epochs: 4
  overlap: false
  log_std_init: -0.5
  log_std_final: null
  use_sde: false
  sde_sample_freq: -1
