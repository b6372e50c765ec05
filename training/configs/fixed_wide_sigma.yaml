# Randomized `fixed` from scratch in the gains space around control2 k = 2, position gain 2 (the
# default's action space and 40 s episodes) with switching_wide_sigma.yaml's recipe: gSDE
# (noise resampled every 4 steps) whose log sigma falls from -1 to -4 over the run, and the
# time-and-energy reward (no linear distance terms; effort 5). The default learns near-constant
# gains, about 10 % better than constant gains on the fine grid; on `switching` this recipe let
# some seeds learn the hand schedule's shape from scratch.
env:
  reward: {x0: 0.0, x0_log: 0.5, own: 0.0, nbr: 0.0, effort: 5.0, collision: 10.0, success: 2.0, global_mix: 0.0}
ppo:
  use_sde: true
  sde_sample_freq: 4
  log_std_init: -1.0
  log_std_final: -4.0
