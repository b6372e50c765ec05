# The default (randomized `fixed`), but the gains space is around the two-regime gain schedule
# (control.GainSchedule, ours, not the paper's): each agent runs control2 at k = 2, position gain 1
# while its own error max(|q_i - P_Xi(q_i)|, max_j |q_i - q_j| over current neighbours) exceeds 1,
# and at k = 3, gain 8 within. That schedule alone beats the constant-gain front
# (docs/learning/fixed.md); the policy scales the schedule's gains per agent (k = k_i·2^a0, g =
# g_i·2^a1), so a = 0 is it.
timesteps: 40000000       # agent-steps (the default's until it took 80 M)
env:
  reward: {x0: 1.0, x0_log: 0.5, own: 0.0, nbr: 0.5, effort: 0.05, collision: 10.0, success: 2.0, global_mix: 0.0}
  action:
    type: gains
    law: control2
    k: 3.0
    position_gain: 8.0
    k_range: 2.0
    gain_range: 2.0
    schedule: {far_k: 2.0, far_gain: 1.0, threshold: 1.0}
ppo: {n_epochs: 4, overlap: false, log_std_init: -0.5, log_std_final: null, use_sde: false, sde_sample_freq: -1}  # pinned: the default's update and exploration before they changed
