"""The paper's analytic laws as policies, simple baselines, and evaluation."""

from .policies import ExpertPolicy, Policy, RandomPolicy, SB3Policy, ZeroPolicy

__all__ = ["ExpertPolicy", "Policy", "RandomPolicy", "SB3Policy", "ZeroPolicy"]
