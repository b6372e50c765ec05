"""RL training against the analytic laws: SB3 (``training.train``) and RLlib (``training.rllib_train``)."""
