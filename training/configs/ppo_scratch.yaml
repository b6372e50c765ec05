# PPO without the imitation warm start (the ablation in the README): standard PPO settings.
bc_episodes: 0
dagger_rounds: 0
ppo: {learning_rate: 0.0003, clip_range: 0.2, target_kl: null}
