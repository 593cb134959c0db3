"""The decoders as they were before their fast forms, kept as the benchmark's and the tests'
reference: ``bench decode --compare`` times both in one run, and the tests check that the
fast forms decode the same bits (``tests/test_bench.py``). Each class overrides only the
methods whose fast form replaced them; the arithmetic of everything else is shared."""

from __future__ import annotations

import torch

from act2comm.coder.system import Transmission
from act2comm.schemes.map_decoder import CodebookDecoder, MapDecoder, decide_bits
from act2comm.schemes.posterior_matching import PosteriorMatching
from act2comm.schemes.random_code import RandomCode


def bitwise_map(decoder: MapDecoder, ll: torch.Tensor) -> torch.Tensor:
    """Bit j's marginals as log-sums over ll viewed as (B, 2^j, 2, 2^(k-j-1)): k passes of
    exp over the whole posterior (an exact tie can read as one-sided by a rounding)."""
    B = ll.shape[0]
    marginals = torch.stack(
        [
            ll.reshape(B, 2**j, 2, 2 ** (decoder.k - j - 1)).logsumexp(3).logsumexp(1)
            for j in range(decoder.k)
        ],
        1,
    )
    return decide_bits(marginals[..., 0], marginals[..., 1], decoder.bitwise_gen)


class ReferenceCodebookDecoder(CodebookDecoder):
    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """A table L_t per step and a (B, M) gather for all received sequences at once."""
        rows = torch.arange(self.codebook.shape[1])[:, None]
        total = torch.zeros(states.shape[0], self.codebook.shape[0], dtype=torch.float64)
        for t in range(self.codebook.shape[2]):
            L = self.log_T[rows, self.codebook[:, :, t].T.long()].permute(0, 2, 1)
            total += L[states[:, t], states[:, t + 1]]
        return total

    bitwise_map = bitwise_map


class ReferenceRandomCode(RandomCode):
    def __init__(self, mdp, spec, policy, seed: int):
        super().__init__(mdp, spec, policy, seed)
        self.decoder = ReferenceCodebookDecoder(mdp, self.codebook, spec.k, seed)


class ReferencePosteriorMatching(PosteriorMatching):
    """The tensor form: every step sorts the posteriors (torch's stable float sort), lays
    out the points, groups them and updates all batch x 2^k posteriors (the table form's
    arithmetic, which its compiled loops keep to the last bit)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **{**kwargs, "form": "table"})
        self.T = torch.tensor(self.mdp.T, dtype=torch.float64)
        self.receiver.bitwise_map = bitwise_map.__get__(self.receiver)

    def _points(self, post: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """theta_m = F_m + u p_m, in the order (posterior descending, ties by index)."""
        if self.order == "index":
            return post.cumsum(1) - post + u[:, None] * post
        p_sorted, order = torch.sort(post, dim=1, descending=True, stable=True)
        theta_sorted = p_sorted.cumsum(1) - p_sorted + u[:, None] * p_sorted
        return torch.empty_like(post).scatter_(1, order, theta_sorted)

    @staticmethod
    def _group(cuts: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        return torch.searchsorted(cuts, theta.contiguous(), right=True)

    def _update(self, cand, post, x, s, s_next):
        """Bayes by a three-way gather of T, new tensors at every step; the messages of
        posterior 0 are dropped once they are half the columns."""
        post = post * self.T[s[:, None], x, s_next[:, None]]
        post = post / post.sum(1, keepdim=True)
        alive = post > 0
        width = int(alive.sum(1).max())
        if width <= post.shape[1] // 2:
            keep = torch.sort(alive.to(torch.int8), dim=1, descending=True, stable=True).indices
            keep = keep[:, :width]
            cand, post = cand.gather(1, keep), post.gather(1, keep)
        return cand, post

    def _start(self, batch: int):
        self._check_batch(batch)
        cand = torch.arange(self.M).expand(batch, -1).clone()
        return cand, torch.full((batch, self.M), 1.0 / self.M, dtype=torch.float64)

    def _full(self, cand, post) -> torch.Tensor:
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
        for t in range(n):
            s = states[:, t]
            theta = self._points(post, u[:, t])
            x_all = self._group(self.inner_cuts[s], theta)
            at = (cand == true[:, None]).int().argmax(1)  # the true message's column
            U[:, :, t] = self._group(self.inner_cuts, theta[rows, at].expand(S, B)).T
            actions[:, t] = x_all[rows, at]
            states[:, t + 1] = self.channel.step(s, actions[:, t], noise[:, t])
            cand, post = self._update(cand, post, x_all, s, states[:, t + 1])
        self._last = (states, u, self._full(cand, post))
        return Transmission(None, U, states, actions, None)

    @torch.no_grad()
    def posterior(self, states: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        cand, post = self._start(states.shape[0])
        for t in range(self.spec.n):
            s = states[:, t]
            x_all = self._group(self.inner_cuts[s], self._points(post, u[:, t]))
            cand, post = self._update(cand, post, x_all, s, states[:, t + 1])
        return self._full(cand, post)
