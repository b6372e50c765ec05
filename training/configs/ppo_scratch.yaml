# Raw-torque PPO from scratch (the README's ablation), in the fast shape of the default.
env: {action: torque}
ppo: {log_std_init: 0.0}
