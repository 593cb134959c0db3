"""Lookahead (Zhang et al., 2019) around any torch optimizer: the paper's "Adam-based
lookahead optimizer" (App. E). torch ships none, and the maintained packages that do pull in
large dependencies, so this is the small, tested wrapper: every ``k`` inner steps the slow
weights move ``alpha`` of the way to the fast ones, and the fast weights restart from them.

The slow weights are taken at the first step, not when the optimizer is built: weights set
in between (a warm start in ``on_fit_start``, after Lightning builds the optimizers) are the
ones Lookahead pulls back to, not the random initialisation.
"""

from __future__ import annotations

import torch


class Lookahead(torch.optim.Optimizer):
    def __init__(self, inner: torch.optim.Optimizer, k: int = 5, alpha: float = 0.5):
        if k < 1 or not 0.0 < alpha <= 1.0:
            raise ValueError(f"Lookahead needs k >= 1 and 0 < alpha <= 1, got {k}, {alpha}")
        self.inner, self.k, self.alpha = inner, k, alpha
        self.param_groups = inner.param_groups
        self.defaults = inner.defaults
        self.state = inner.state
        self.slow: list[torch.Tensor] | None = None  # taken at the first step
        self.inner_steps = 0
        self._optimizer_step_pre_hooks: dict = {}
        self._optimizer_step_post_hooks: dict = {}

    def _params(self):
        return [p for g in self.param_groups for p in g["params"]]

    @torch.no_grad()
    def step(self, closure=None):
        if self.slow is None:
            self.slow = [p.detach().clone() for p in self._params()]
        loss = self.inner.step(closure)
        self.inner_steps += 1
        if self.inner_steps % self.k == 0:
            for slow, fast in zip(self.slow, self._params(), strict=True):
                slow.add_(fast - slow, alpha=self.alpha)
                fast.copy_(slow)
        return loss

    def reset(self) -> None:
        """Forget the inner optimizer's state and the slow weights: the next step is a fresh
        optimizer's first (at the rates the param groups hold)."""
        self.inner.state.clear()
        self.slow, self.inner_steps = None, 0

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.inner.zero_grad(set_to_none=set_to_none)

    def state_dict(self) -> dict:
        return {
            "inner": self.inner.state_dict(),
            "slow": None if self.slow is None else [s.clone() for s in self.slow],
            "inner_steps": self.inner_steps,
        }

    def load_state_dict(self, state: dict) -> None:
        self.inner.load_state_dict(state["inner"])
        saved = state["slow"]
        self.slow = (
            None
            if saved is None
            else [  # on the parameters' device
                s.detach().to(p.device, p.dtype).clone()
                for s, p in zip(saved, self._params(), strict=True)
            ]
        )
        self.inner_steps = int(state["inner_steps"])
        self.param_groups = self.inner.param_groups
        self.state = self.inner.state

    def __repr__(self) -> str:
        return f"Lookahead(k={self.k}, alpha={self.alpha}, {self.inner!r})"
