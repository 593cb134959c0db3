"""The decoders as they were before their fast forms, kept as the benchmark's and the tests'
reference: ``bench decode --compare`` times both in one run, and the tests check that the
fast forms decode the same bits (``tests/test_bench.py``). Each class overrides only the
methods whose fast form replaced them; the arithmetic of everything else is shared."""

from __future__ import annotations

import torch

from act2comm.schemes.map_decoder import CodebookDecoder, MapDecoder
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
    zero, one = marginals[..., 0], marginals[..., 1]
    tie = torch.rand(one.shape, generator=decoder.bitwise_gen) < 0.5
    return torch.where(one == zero, tie, one > zero).long()


class ReferenceCodebookDecoder(CodebookDecoder):
    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """A table L_t per step and a (B, M) gather for all received sequences at once."""
        rows = torch.arange(self.codebook.shape[1])[:, None]
        total = torch.zeros(states.shape[0], self.codebook.shape[0], dtype=torch.float64)
        for t in range(self.codebook.shape[2]):
            L = self.log_T[rows, self.codebook[:, :, t].T].permute(0, 2, 1)
            total += L[states[:, t], states[:, t + 1]]
        return total

    bitwise_map = bitwise_map


class ReferenceRandomCode(RandomCode):
    def __init__(self, mdp, spec, policy, seed: int):
        super().__init__(mdp, spec, policy, seed)
        self.decoder = ReferenceCodebookDecoder(mdp, self.codebook, spec.k, seed)


class ReferencePosteriorMatching(PosteriorMatching):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.receiver.bitwise_map = bitwise_map.__get__(self.receiver)

    def _points(self, post: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """torch's stable float sort, descending."""
        if self.order == "index":
            return post.cumsum(1) - post + u[:, None] * post
        p_sorted, order = torch.sort(post, dim=1, descending=True, stable=True)
        theta_sorted = p_sorted.cumsum(1) - p_sorted + u[:, None] * p_sorted
        return torch.empty_like(post).scatter_(1, order, theta_sorted)

    @staticmethod
    def _group(cuts: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        return torch.searchsorted(cuts, theta.contiguous(), right=True)

    def _update(self, cand, post, x, s, s_next):
        """Bayes by a three-way gather of T, new tensors at every step."""
        post = post * self.T[s[:, None], x, s_next[:, None]]
        post = post / post.sum(1, keepdim=True)
        alive = post > 0
        width = int(alive.sum(1).max())
        if width <= post.shape[1] // 2:
            keep = torch.sort(alive.to(torch.int8), dim=1, descending=True, stable=True).indices
            keep = keep[:, :width]
            cand, post = cand.gather(1, keep), post.gather(1, keep)
        return cand, post
