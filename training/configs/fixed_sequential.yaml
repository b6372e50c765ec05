# The default until the update moved beside the rollout (issue 14): the same env, reward,
# exploration and selection, 64x64 nets with 4 epochs per update and the update after each
# rollout (the README's `defc-s*` and `fixed-wide-sigma` / `fixed-default-*` runs).
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
ppo:
  n_epochs: 4
  overlap: false
