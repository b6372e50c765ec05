"""numba kernels: the core's held-torque and law RK4 (``rk4``) and the env step (``env_step``)."""
