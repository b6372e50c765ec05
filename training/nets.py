"""Network pieces for the SB3 policies.

``Tanh`` is the policies' ``tanh`` activation, computed as 2·σ(2x) − 1 with the derivative
1 − y² from the saved output. It agrees with ``torch.tanh`` to 2e-7 (value) and 4e-7
(gradient) in float32 and propagates NaN, but on CPUs whose ``torch.tanh`` kernel is slow
(the AMD EPYC of these machines: 2.7 ms against 0.7 ms for 8192 × 64, one thread) it is
several times faster, and tanh was a quarter of a PPO update there
(``python benchmarks/profile_update.py``).
"""

from __future__ import annotations

from typing import Any

import torch as th


def _tanh(x: th.Tensor) -> th.Tensor:
    """y = 2σ(2x) − 1."""
    return th.sigmoid(x * 2.0).mul_(2.0).sub_(1.0)


class _TanhFn(th.autograd.Function):
    """y = 2σ(2x) − 1, dy/dx = 1 − y² (the gradient reads the saved output only)."""

    @staticmethod
    def forward(ctx: Any, x: th.Tensor) -> th.Tensor:
        y = _tanh(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> th.Tensor:
        (y,) = ctx.saved_tensors
        return th.addcmul(grad, grad * y, y, value=-1.0)


class Tanh(th.nn.Module):
    """Drop-in for ``torch.nn.Tanh`` (see the module docstring)."""

    def forward(self, x: th.Tensor) -> th.Tensor:
        if th.is_grad_enabled() and x.requires_grad:
            return _TanhFn.apply(x)
        return _tanh(x)  # the rollout's forward passes: no autograd node to build


#: the config's ``activation`` names
ACTIVATIONS: dict[str, type[th.nn.Module]] = {"tanh": Tanh, "relu": th.nn.ReLU}
