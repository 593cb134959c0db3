"""Reward-constrained posterior matching over the EAS channel (Horstein; Shayevitz & Feder),
a scheme beyond the paper: ``python evaluate.py scheme=posterior_matching``.

The feedback of this channel is perfect -- the transmitter sees every state the receiver
sees -- so it can track the receiver's exact posterior over all 2^k messages. At step t both
sides order the messages by that posterior (descending; ties by message index), lay them
end to end on [0, 1) with lengths equal to their posterior masses, and give every message a
point theta_m = F_m + u_t p_m inside its own interval, F_m being the mass before it and u_t
a uniform both sides draw from a common seed (the shared randomness that splits a boundary
message between groups without losing information). Cutting [0, 1) at the cumulative
target policy pi(.|s) into |X| consecutive groups gives each message an action for every
state: the decision rule u_t(s) = the group of theta_m under pi(.|s). The transmitter plays
the true message's rule at s_t; both sides then update p_m <- p_m T(s_{t+1} | s_t, u_t^m(s_t))
/ Z. Because the true message's point is uniform on [0, 1) given the receiver's view, the
action is distributed exactly as pi(.|s_t) at every step: with pi = pi*_V of Theorem 2 the
long-run reward is V by construction. After n steps the receiver decodes by MAP (block or
bitwise) from the posterior.
"""

from __future__ import annotations

import numpy as np
import torch

from act2comm.bits import bit_weights
from act2comm.channel import EASChannel
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import Transmission
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP
from act2comm.schemes.map_decoder import MAP_DECODERS, MapDecoder

MAX_K = 20  # exact posteriors over 2^k messages
ORDERS = ("posterior", "index")  # how messages are laid on [0, 1) at each step
MAX_CELLS = 1 << 26  # batch x 2^k posterior entries held at once (float64: 512 MiB)


def descending_order(post: torch.Tensor) -> torch.Tensor:
    """The permutation that sorts each row of ``post`` (B, M), >= 0, descending, ties by
    index: torch.sort(post, 1, descending=True, stable=True).indices, computed as numpy's
    stable sort of the negated float64 bit patterns (for numbers >= 0 the bit pattern orders
    as the value), which ran 5-8x faster than torch's float sort here."""
    keys = -post.contiguous().view(torch.int64).numpy()
    return torch.from_numpy(np.argsort(keys, axis=1, kind="stable"))


class PosteriorMatching:
    decoders = MAP_DECODERS

    def __init__(
        self,
        mdp: TabularMDP,
        spec: CodeSpec,
        policy: np.ndarray,
        seed: int,
        order: str = "posterior",
    ):
        if order not in ORDERS:
            raise ConfigError(f"posterior matching order must be one of {ORDERS}, got {order!r}")
        self.order = order
        if spec.k > MAX_K:
            raise ConfigError(f"posterior matching keeps exact posteriors: k = {spec.k} > {MAX_K}")
        self.mdp, self.spec, self.channel = mdp, spec, EASChannel(mdp)
        self.target = np.asarray(policy, dtype=float)
        self.M, self.weights = 2**spec.k, bit_weights(spec.k)
        cdf = torch.tensor(self.target, dtype=torch.float64).cumsum(1)
        self.inner_cuts = cdf[:, :-1].contiguous()  # (S, X - 1): the group boundaries
        self.T = torch.tensor(mdp.T, dtype=torch.float64)
        self.shared = torch.Generator().manual_seed(seed + 7919)  # the common randomness
        self.receiver = _Receiver(self, seed)
        self._last = None  # (states, shared uniforms, posterior) of the last transmission

    def _points(self, post: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """theta_m = F_m + u p_m for every message, F_m the mass of the messages ordered
        before m (by posterior, descending, ties by index; or by index): (B, M)."""
        if self.order == "index":
            return post.cumsum(1) - post + u[:, None] * post
        order = descending_order(post)
        p_sorted = post.gather(1, order)
        theta_sorted = p_sorted.cumsum(1).sub_(p_sorted).add_(u[:, None] * p_sorted)
        return torch.empty_like(post).scatter_(1, order, theta_sorted)

    @staticmethod
    def _group(cuts: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """The group (action) of each point: the number of cuts at or below it. ``cuts``
        (R, X - 1) row by row against ``theta`` (R, N) (one comparison per cut: |X| is small,
        where a binary search per point cost more)."""
        cuts = cuts.unbind(1)
        group = (cuts[0][:, None] <= theta).long()
        for cut in cuts[1:]:
            group += cut[:, None] <= theta
        return group

    def _groups(self, theta: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """The group of each point under pi(.|s) for its slot's state s: (B, M) actions."""
        return self._group(self.inner_cuts[s], theta)

    def _update(self, cand, post, x, s, s_next):
        """Bayes in place on ``post``, p_m <- p_m T(s_{t+1} | s_t, x_m) / Z, then drop the
        messages of posterior 0 once they are half the columns (exact: they keep posterior 0
        and add no mass before anyone; the survivors keep their index order, so ties still
        break by index)."""
        post = post.mul_(self.T[s, :, s_next].gather(1, x))  # T(s_{t+1} | s_t, x_m), row by row
        post = post.div_(post.sum(1, keepdim=True))
        width = int(post.count_nonzero(1).max())
        if width <= post.shape[1] // 2:
            alive = (post > 0).to(torch.int8)
            keep = torch.sort(alive, dim=1, descending=True, stable=True).indices
            keep = keep[:, :width]
            cand, post = cand.gather(1, keep), post.gather(1, keep)
        return cand, post

    def _start(self, batch: int):
        """Every message a candidate, uniform prior: candidate ids and posteriors (B, M)."""
        if batch * self.M > MAX_CELLS:
            raise ConfigError(
                f"posterior matching holds batch x 2^k = {batch} x {self.M} probabilities; "
                f"use batch_size <= {MAX_CELLS // self.M}"
            )
        cand = torch.arange(self.M).expand(batch, -1).clone()
        return cand, torch.full((batch, self.M), 1.0 / self.M, dtype=torch.float64)

    def _full(self, cand, post) -> torch.Tensor:
        """The posterior over all 2^k messages: (B, M)."""
        return torch.zeros(post.shape[0], self.M, dtype=torch.float64).scatter_(1, cand, post)

    @torch.no_grad()
    def transmit(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        B, n, S = bits.shape[0], self.spec.n, self.mdp.n_states
        cand, post = self._start(B)
        true = (bits * self.weights).sum(1)
        rows = torch.arange(B)
        u = torch.rand(B, n, generator=self.shared, dtype=torch.float64)
        noise = torch.rand(B, n, generator=gen, dtype=torch.float64)
        states = torch.empty(B, n + 1, dtype=torch.long)
        actions = torch.empty(B, n, dtype=torch.long)
        U = torch.empty(B, S, n, dtype=torch.long)
        states[:, 0] = slots
        at = true  # the true message's column (every message a column until some drop out)
        for t in range(n):
            s = states[:, t]
            theta = self._points(post, u[:, t])
            x_all = self._groups(theta, s)
            # the true message's decision rule u_t(s) for every state s: its group under pi(.|s)
            U[:, :, t] = self._group(self.inner_cuts, theta[rows, at].expand(S, B)).T
            actions[:, t] = x_all[rows, at]
            states[:, t + 1] = self.channel.step(s, actions[:, t], noise[:, t])
            width = cand.shape[1]
            cand, post = self._update(cand, post, x_all, s, states[:, t + 1])
            if cand.shape[1] < width:
                at = (cand == true[:, None]).int().argmax(1)
        self._last = (states, u, self._full(cand, post))
        return Transmission(None, U, states, actions, None)

    @torch.no_grad()
    def posterior(self, states: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The receiver's posterior after s_0 .. s_n, given the shared uniforms: (B, M)."""
        cand, post = self._start(states.shape[0])
        for t in range(self.spec.n):
            s = states[:, t]
            x_all = self._groups(self._points(post, u[:, t]), s)
            cand, post = self._update(cand, post, x_all, s, states[:, t + 1])
        return self._full(cand, post)

    def decode(self, states: torch.Tensor, rules=MAP_DECODERS) -> dict[str, torch.Tensor]:
        return self.receiver.decode(states, rules)


class _Receiver(MapDecoder):
    """MAP from the receiver's posterior. The shared uniforms of a batch are those its
    transmission drew; when the states are those the transmitter just produced, its copy of
    the receiver's posterior is the same computation on the same inputs and is reused (a
    test checks that recomputing it from the states alone gives the same numbers)."""

    def __init__(self, scheme: PosteriorMatching, seed: int):
        super().__init__(scheme.spec.k, seed, limit=MAX_K)
        self.scheme = scheme

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        last_states, u, post = self.scheme._last
        if not torch.equal(states, last_states):
            post = self.scheme.posterior(states, u)
        return torch.log(post)  # a uniform prior: log posterior = log likelihood + const
