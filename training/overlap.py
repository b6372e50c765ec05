"""PPO whose update runs beside the next rollout (``ppo.overlap``): two cores, one policy lag.

SB3's PPO alternates a rollout (the env and the policy's forward passes) with an update on
it, so one of a 2-core machine's cores idles. With ``ppo.overlap`` the update of rollout *i*
runs in a second thread while rollout *i + 1* is collected by a *behaviour* copy of the policy
holding the parameters from before that update: each rollout is collected by the policy one
update behind the learner (θᵢ collects rollout *i + 1*; the update on it starts from θᵢ₊₁).
PPO's ratio is taken against the behaviour policy's log-probabilities stored with the rollout,
so the clip bounds the step from the policy that acted, as in asynchronous PPO (APPO). The
value targets and GAE are the behaviour policy's, as in the sequential algorithm.

Everything that reads or writes the learner runs between the two threads' work: the callbacks'
``on_rollout_start`` (the σ schedule's write of log σ) before the behaviour copy is synced,
their ``on_step`` calls (validation, checkpoints, the time limit) replayed after the update
has joined, once per env step of the rollout, each with that step's agent-step count. The
learner they see then has as many updates as the sequential policy at that step, so a
validation row is labelled as in a sequential run. The two threads draw from different
generators (the rollout from torch's, the update's minibatch shuffle from NumPy's; the update's
gSDE resampling, which its loss does not read, is skipped), so a run is as reproducible as a
sequential one, and its first rollout is the sequential run's (``tests/test_training.py``).
Each thread needs a core of its own: run it with ``threads: 1``.
"""

from __future__ import annotations

import functools
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

#: model attributes the overlap adds (kept out of ``model.save``)
_STATE = ("_behaviour", "_spare_buffer", "_update_due", "_executor", "overlap_clock")


class _Steps:
    """A callback stand-in for the rollout thread: the real callbacks run after the join."""

    def on_rollout_start(self) -> None:
        pass

    def update_locals(self, locals_: dict[str, Any]) -> None:
        pass

    def on_step(self) -> bool:
        return True

    def on_rollout_end(self) -> None:
        pass


class _Behaviour:
    """The model as the rollout thread sees it: every attribute the model's, but ``policy``
    the behaviour copy (reads and writes of other attributes go to the model)."""

    def __init__(self, model: Any, policy: Any) -> None:
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "policy", policy)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._model, name, value)


def _no_noise(*args: Any) -> None:
    pass


def _update(cls: type, model: Any) -> float:
    """``cls.train`` on ``model`` (the update thread), timed. PPO's update resamples gSDE's
    noise matrices, which its loss does not read (log-probabilities and entropy do not depend
    on them): skipped here, as that draw from torch's generator would race the rollout's."""
    pol = model.policy
    pol.reset_noise = _no_noise  # shadows the method for the update
    t0 = time.perf_counter()
    try:
        cls.train(model)
        return time.perf_counter() - t0
    finally:
        del pol.reset_noise


@functools.cache
def _overlapped(cls: type) -> type:
    """``cls`` (an SB3 PPO class) with the update beside the next rollout."""

    def collect_rollouts(
        self: Any, env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int
    ) -> bool:
        callback.on_rollout_start()  # the learner is idle here: the σ schedule writes it
        beh = self._behaviour
        beh.load_state_dict(self.policy.state_dict())  # θᵢ: the learner before its update
        fill = rollout_buffer
        pending = None
        if self._update_due:  # the buffer learn() hands over is the one to train on
            fill, self._spare_buffer = self._spare_buffer, rollout_buffer
            pending = self._executor.submit(_update, cls, self)
            self._update_due = False
        try:
            cls.collect_rollouts(_Behaviour(self, beh), env, _Steps(), fill, n_rollout_steps)
        finally:
            if pending is not None:
                t0 = time.perf_counter()
                self.overlap_clock["update_s"] += pending.result()  # re-raises its exception
                self.overlap_clock["wait_s"] += time.perf_counter() - t0
        self.rollout_buffer = fill  # what learn()'s next train() call schedules
        end = self.num_timesteps
        try:  # the callbacks see the agent-step count of each step, as in sequential PPO
            for j in range(n_rollout_steps):
                self.num_timesteps = end - (n_rollout_steps - 1 - j) * env.num_envs
                if not callback.on_step():
                    return False
        finally:
            self.num_timesteps = end  # what was collected
        callback.on_rollout_end()
        return True

    def train(self: Any) -> None:
        self._update_due = True  # runs beside the next rollout (collect_rollouts)

    def learn(self: Any, *args: Any, **kwargs: Any) -> Any:
        # the last rollout's update is due at the end: it runs beside the next learn()'s first
        # rollout, so learn() calls in a row train on every rollout, as sequential PPO does
        try:
            return cls.learn(self, *args, **kwargs)
        finally:
            self._executor.shutdown(wait=True)
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="ppo-update")

    def _excluded_save_params(self: Any) -> list[str]:
        return [*cls._excluded_save_params(self), *_STATE]

    return type(
        cls.__name__,
        (cls,),
        {
            "collect_rollouts": collect_rollouts,
            "train": train,
            "learn": learn,
            "_excluded_save_params": _excluded_save_params,
        },
    )


def overlap_update(model: Any, compiled: bool = False) -> Any:
    """Make the PPO ``model`` update beside its next rollout (module docstring): a behaviour
    copy of its policy (``torch.compile``'d forward where ``compiled``) collects the rollouts.
    Returns ``model``, whose class becomes the overlapped subclass of its own."""
    import copy

    from stable_baselines3 import PPO

    if not isinstance(model, PPO):
        raise ValueError(
            f"ppo.overlap needs a PPO model, got {type(model).__name__}; set algo: ppo or "
            "ppo.overlap: false"
        )
    import torch as th

    pol = model.policy
    with th.random.fork_rng():  # its initial weights, overwritten, do not draw from the run's
        beh = model.policy_class(
            model.observation_space,
            model.action_space,
            model.lr_schedule,
            use_sde=model.use_sde,
            **model.policy_kwargs,
        )
    beh.load_state_dict(pol.state_dict())
    beh.set_training_mode(False)
    if compiled:
        beh.forward = th.compile(beh.forward)
    model.__class__ = _overlapped(type(model))
    model._behaviour = beh
    model._spare_buffer = copy.deepcopy(model.rollout_buffer)
    model._update_due = False
    model._executor = ThreadPoolExecutor(1, thread_name_prefix="ppo-update")
    #: seconds spent in the update thread, and waiting for it after a rollout
    model.overlap_clock = {"update_s": 0.0, "wait_s": 0.0}
    return model
