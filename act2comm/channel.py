"""The extended action-state (EAS) channel (Sec. 5, "Channel transform"), batched in torch.

The input at step t is a decision rule u_t (one action per state); the controller plays
x_t = u_t(s_t) and the MDP moves to s_{t+1} ~ T(.|s_t, x_t). A codeword U is |S| x n decision
rules. Everything is vectorized over a batch of B messages and seeded by a torch.Generator.
The channel lives on the CPU (its loop is compiled with numba): it takes codewords on any
device and hands the states and actions back on the codewords' device.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange

from act2comm.mdp import TabularMDP
from act2comm.runtime.compiled import threads


def action_dtype(n_actions: int) -> np.dtype:
    """The smallest signed integer type that holds actions 0 .. n_actions - 1: the classical
    schemes keep their decision rules (B, S, n) in it (int8 up to 128 actions)."""
    return next(
        np.dtype(t) for t in (np.int8, np.int16, np.int32) if n_actions - 1 <= np.iinfo(t).max
    )


@njit(cache=True)
def next_state(cdf, v):  # pragma: no cover (compiled)
    """s' = min{j : v < CDF(j)} for one CDF row: the comparisons of :meth:`EASChannel.step`."""
    s_next = 0
    for j in range(cdf.shape[0]):
        if v >= cdf[j]:
            s_next += 1
    return s_next


@njit(parallel=True, cache=True)
def _play(cdf_rows, U, u, states, actions):  # pragma: no cover (compiled)
    """The loop of :meth:`EASChannel.rollout`, compiled (numba), messages in parallel: the
    same comparisons as :meth:`EASChannel.step`, so the same states for the same uniforms."""
    B, S, n = U.shape
    X = cdf_rows.shape[0] // S
    for b in prange(B):
        s = states[b, 0]
        for t in range(n):
            x = U[b, s, t]  # x_t = U[s_t, t]
            actions[b, t] = x
            states[b, t + 1] = s = next_state(cdf_rows[s * X + x], u[b, t])


class EASChannel:
    """Samples ``s_{t+1} ~ T[s_t, U[s_t, t]]`` exactly, by inverse CDF, for B messages at once."""

    def __init__(self, mdp: TabularMDP):
        self.n_states, self.n_actions = mdp.n_states, mdp.n_actions
        cdf = torch.tensor(mdp.T).cumsum(dim=-1)  # float64, as the validated T
        cdf[..., -1] = 1.0  # rows sum to 1 within 1e-9: make the last bin absorb rounding
        self.cdf_rows = cdf.reshape(-1, self.n_states)  # row s * X + x: CDF of T(.|s, x)
        self.reward = torch.tensor(mdp.r, dtype=torch.float32)  # r[s, x]

    def step(self, s: torch.Tensor, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Next states for states ``s`` (B,), actions ``x`` (B,) and uniforms ``u`` (B,) in
        [0, 1): s' = min{j : u < CDF(j | s, x)}, i.e. s' ~ T(.|s, x) (at most S - 1, as the
        last CDF entry is 1)."""
        cdf = self.cdf_rows.index_select(0, s * self.n_actions + x)  # (B, S)
        return (u[:, None] >= cdf).sum(dim=-1)

    def rollout(
        self, s0: torch.Tensor, U: torch.Tensor, gen: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Play codewords ``U`` (B, S, n) from states ``s0`` (B,).

        Returns the states (B, n + 1), s_0 ... s_n, and the actions (B, n), x_t = U[s_t, t],
        on U's device (played on the CPU, with the CPU generator ``gen``).
        """
        B, _, n = U.shape
        states = torch.empty(B, n + 1, dtype=torch.long, device="cpu")
        actions = torch.empty(B, n, dtype=torch.long, device="cpu")
        states[:, 0] = s0.cpu()
        u = torch.rand(B, n, generator=gen, dtype=torch.float64, device="cpu")
        threads()
        _play(
            self.cdf_rows.numpy(),
            U.cpu().contiguous().numpy(),
            u.numpy(),
            states.numpy(),
            actions.numpy(),
        )
        return states.to(U.device), actions.to(U.device)

    def rewards(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """r(s_t, x_t) along rollouts: (B, n)."""
        return self.reward.to(states.device)[states[:, :-1], actions]
