"""The paper's model: Lagrangian dynamics, the control laws and their potentials, metrics."""
