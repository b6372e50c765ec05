"""The environments: the core's components (actions, safety filter, pipeline, observation,
reward), ``BatchCore`` and the PettingZoo, Gymnasium and vector shells around it."""
