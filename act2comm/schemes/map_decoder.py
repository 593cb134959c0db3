"""Exact MAP decoding over the EAS channel (block MAP minimises BLER, bitwise MAP
minimises BER), both from one per-message posterior under a uniform prior.

* :class:`CodebookDecoder` -- codes whose codeword U_m does not depend on the channel output:
  the random code and a Markov (no-feedback) Act2Comm encoder; the 2^k codewords are
  enumerated once.
* :class:`PrefixTreeDecoder` -- a feedback Act2Comm encoder: round tau's decision rules depend
  on the message blocks b_1 .. b_tau and on the states of the rounds before, so for each
  received sequence the encoder is re-run on every candidate with the observed states as its
  feedback. Candidates sharing b_1 .. b_tau share rounds 1 .. tau, so the rounds are computed
  as a prefix tree (:class:`PrefixTree`): 2^mu nodes at round 1, 2^(2 mu) at round 2, ...,
  2^k leaves.
* :class:`BeamDecoder` -- the same tree with each received sequence's W most likely prefixes
  expanded per round: near-MAP at any k (not a MAP decoder, ours), exact at W >= 2^(k - mu).
"""

from __future__ import annotations

import numpy as np
import torch

from act2comm.bits import all_values, bit_weights
from act2comm.coder.encoder import Encoder
from act2comm.coder.quantizer import quantize
from act2comm.errors import ConfigError
from act2comm.mdp import TabularMDP
from act2comm.runtime.compiled import threads
from act2comm.schemes import kernels

MAX_K = 16
TREE_BYTES = 256 << 20  # the prefix tree's (and the beam's) nodes alive at once
MAP_DECODERS = ("ml", "ml_bitwise")  # block MAP, bitwise MAP
SCORE_BYTES = 16 << 20  # the rows of (B, 2^k) float64 scores one decoding step holds


def check_enumerable(k: int, limit: int = MAX_K, instead: str = "") -> None:
    """Exact MAP enumerates all 2^k messages: refuse k > limit before any work, naming what
    works at that k (``instead``)."""
    if k > limit:
        also = f"; {instead}" if instead else ""
        raise ConfigError(f"exact MAP decoding enumerates 2^k codewords: k = {k} > {limit}{also}")


def all_messages(k: int, limit: int = MAX_K) -> torch.Tensor:
    """The bits of every message m = 0 .. 2^k - 1 (most significant bit first): (2^k, k)."""
    check_enumerable(k, limit)
    return all_values(k)


def decide_bits(zero: torch.Tensor, one: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Each bit from its two marginals (any common scale): the larger one's value, an exact
    tie drawn at random from ``gen``."""
    tie = torch.rand(one.shape, generator=gen) < 0.5
    return torch.where(one == zero, tie, one > zero).long()


def log_transitions(mdp: TabularMDP) -> torch.Tensor:
    """log T(s' | s, x), -inf where T = 0: (S, X, S)."""
    with np.errstate(divide="ignore"):
        return torch.tensor(np.log(mdp.T), dtype=torch.float64)


class MapDecoder:
    """Block and bitwise MAP from a log-likelihood over the 2^k messages; subclasses give
    :meth:`log_likelihood`. Ties are broken at random with generators of their own (one per
    rule), so neural and MAP decoding of the same seed see the same messages and noise, and
    each rule's result does not depend on which other rules run."""

    def __init__(self, k: int, seed: int = 0, limit: int = MAX_K):
        self.message_bits, self.k = all_messages(k, limit), k  # (M, k)
        self.block_gen = torch.Generator().manual_seed(seed)
        self.bitwise_gen = torch.Generator().manual_seed(seed + 1)

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """log P(s_1 .. s_n | s_0, message m) for every m: (B, n + 1) -> (B, M)."""
        raise NotImplementedError

    def block_map(self, ll: torch.Tensor) -> torch.Tensor:
        """The most likely message (uniform prior), ties broken at random: bits (B, k)."""
        noise = torch.rand(ll.shape, generator=self.block_gen, dtype=torch.float64)
        best = torch.where(ll == ll.max(1, keepdim=True).values, noise, -1.0).argmax(1)
        return self.message_bits[best]

    def bitwise_map(self, ll: torch.Tensor) -> torch.Tensor:
        """Each bit's most likely value under the message posterior: bits (B, k). The
        posterior is exp(ll - max), taken once; bit j's two marginals are its sums over the
        messages whose bit j is 0 and 1, both halves in message order (kernels.bit_marginals),
        so a tie (the same masses on both sides) compares equal and is broken at random
        (log-sums of each half, the first form, missed such ties by a rounding of 1e-15)."""
        p = (ll - ll.max(1, keepdim=True).values).exp_()  # the posterior times a constant
        sums = torch.empty(ll.shape[0], self.k, 2, dtype=torch.float64)
        threads()
        kernels.bit_marginals(p.numpy(), sums.numpy())  # P(bit j = 0), P(bit j = 1)
        return decide_bits(sums[..., 0], sums[..., 1], self.bitwise_gen)

    def rows_log_likelihood(self, states: torch.Tensor, rows: slice) -> torch.Tensor:
        """:meth:`log_likelihood` of the received sequences ``states[rows]``."""
        return self.log_likelihood(states[rows])

    def decode(self, states: torch.Tensor, rules=MAP_DECODERS) -> dict[str, torch.Tensor]:
        """Decoded bits per rule (``ml``, ``ml_bitwise``) from one posterior computation, in
        chunks of rows that hold :data:`SCORE_BYTES` of scores each. A rule's tie-breaking
        uniforms are drawn row after row from its own generator, and a generator's draws
        for consecutive chunks are its draws for the whole batch, so the bits do not depend
        on the chunk size."""
        rule = {"ml": self.block_map, "ml_bitwise": self.bitwise_map}
        step = max(1, SCORE_BYTES // (8 * len(self.message_bits)))
        parts = {name: [] for name in rules}
        for a in range(0, states.shape[0], step):
            ll = self.rows_log_likelihood(states, slice(a, a + step))
            for name in rules:
                parts[name].append(rule[name](ll))
        return {name: torch.cat(parts[name]) for name in rules}


class CodebookDecoder(MapDecoder):
    """Scores received state sequences against all 2^k codewords ``codebook`` (M, S, n)."""

    def __init__(self, mdp: TabularMDP, codebook: torch.Tensor, k: int, seed: int = 0):
        super().__init__(k, seed)
        self.codebook, self.log_T = codebook, log_transitions(mdp)
        self._rules = None  # the codebook as the compiled loop reads it, made on first use

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        """sum_t log T(s_{t+1} | s_t, U_m[s_t, t]) for every m, summed over t in order, in a
        compiled loop (schemes/kernels.py) over the received sequences in parallel."""
        if self._rules is None:
            self._rules = kernels.as_rules(self.codebook)
        out = torch.empty(states.shape[0], self.codebook.shape[0], dtype=torch.float64)
        threads()
        kernels.codebook_log_likelihood(
            self.log_T.numpy(), self._rules, states.contiguous().numpy(), out.numpy()
        )
        return out


class PrefixTree:
    """A feedback (or Markov) encoder's candidates grown round by round.

    Round tau's decision rules depend only on the blocks b_1 .. b_tau and the states of the
    rounds before (the encoder attends over rows 0 .. tau), so candidates sharing b_1 .. b_tau
    share rounds 1 .. tau: the candidates of one received sequence are the nodes of a tree,
    2^mu children per node and round. At round tau every node gets z^(tau) from the encoder,
    fed its prefix and the feedback rows built from the *observed* states with the actions
    this candidate would have played; its decision rules then score the round's observed
    transitions. A node of likelihood 0 is dropped with its whole subtree (exact: its leaves
    all have likelihood 0). A causal encoder (``model.net.encoder_attention=causal``) runs one
    row a child, on its parent's cached keys and values. With ``width`` W, only each
    sequence's W most likely nodes are expanded after a round (a beam; W >= 2^(k - mu) keeps
    every node: the exact tree).
    Received sequences are processed ``chunk`` at a time so that the nodes alive at once
    take about ``budget`` bytes (:meth:`node_bytes`).
    """

    def __init__(self, encoder: Encoder, mdp: TabularMDP, width: int | None, budget: int):
        self.encoder, self.spec, self.n_actions = encoder, encoder.spec, mdp.n_actions
        self.width, self.log_T = width, log_transitions(mdp)
        self.blocks = 2.0 * all_values(self.spec.mu) - 1.0  # every block b as +-1, (2^mu, mu)
        nodes = 2**self.spec.k if width is None else min(width, 2**self.spec.k) << self.spec.mu
        self.chunk = max(1, budget // (nodes * self.node_bytes()))

    def node_bytes(self) -> int:
        """One node's memory at the last round, roughly: its message and feedback rows and
        the encoder's activations on them (float32): about 16 model widths a row (the
        attention's projections, its feed-forward 4d, the norms) and the attention weights
        (4 heads x rows), and a causal encoder's cached keys and values (2d a layer)."""
        enc, rounds, d = self.encoder, self.spec.rounds, self.encoder.project.out_features
        cached = 2 * d * len(enc.transformer.layers) if enc.causal else 0
        return 4 * rounds * (self.spec.mu + enc.feedback_width + 16 * d + 4 * rounds + cached)

    @torch.no_grad()
    def leaves(self, states: torch.Tensor):
        """Every received sequence's surviving candidates: owner (L,), the candidate's bits
        (L, k) and its log-likelihood (L,), float64, on the CPU, grouped by owner."""
        parts = [self._grow(part) for part in states.split(self.chunk)]
        owner = torch.cat([o + i * self.chunk for i, (o, _, _) in enumerate(parts)])  # chunk i
        # starts at sequence i * chunk
        return owner, torch.cat([b for _, b, _ in parts]), torch.cat([ll for _, _, ll in parts])

    def _grow(self, states: torch.Tensor):
        spec, enc, A, device = self.spec, self.encoder, len(self.blocks), self.encoder.device
        steps, B = spec.steps_per_round, states.shape[0]
        states, log_T, blocks = (t.to(device) for t in (states, self.log_T, self.blocks))
        # the live nodes: owner (received sequence), message prefix rows, feedback rows,
        # log-likelihood so far
        owner = torch.arange(B, device=device)
        message = torch.empty(B, 0, spec.mu, device=device)
        feedback = enc.first_feedback(states[:, 0])[:, None]  # C^(1)
        ll = torch.zeros(B, dtype=torch.float64, device=device)
        cache = enc.round_by_round(B)  # a causal encoder's keys and values, per node
        for tau in range(spec.rounds):
            nodes = len(owner)  # children: node p gets p * 2^mu + b, leaves in message order
            owner, ll = owner.repeat_interleave(A), ll.repeat_interleave(A)
            message = torch.cat(
                [message.repeat_interleave(A, 0), blocks.repeat(nodes, 1)[:, None]], 1
            )
            feedback = feedback.repeat_interleave(A, 0)
            if cache is not None:
                cache = [c.repeat_interleave(A, 0) for c in cache]
            z = enc.round_belief(message, feedback, tau, cache)  # z^(tau), (nodes, S, steps)
            U = quantize(z, self.n_actions)  # Sec. 5 (3b)
            seg = states[owner, tau * steps : (tau + 1) * steps + 1]  # the round's states
            node, at = torch.arange(len(U), device=device), torch.arange(steps, device=device)
            x = U[node[:, None], seg[:, :-1], at]  # u_t(s_t)
            ll = ll + log_T[seg[:, :-1], x, seg[:, 1:]].sum(1)  # log T(s_{t+1}|s_t, x_t)
            keep = ll > -torch.inf
            if self.width is not None and tau + 1 < spec.rounds:
                keep = keep.nonzero()[:, 0]
                keep = keep[_top_per_owner(owner[keep], ll[keep], self.width)]
            owner, ll, message = owner[keep], ll[keep], message[keep]
            if cache is not None:
                cache = [c[keep] for c in cache]
            if tau + 1 < spec.rounds:
                rows = enc.feedback_rows(seg[keep], x[keep])[:, None]  # C_tau
                feedback = torch.cat([feedback[keep], rows], 1)
        bits = (message > 0).long().reshape(len(owner), spec.k)
        return owner.cpu(), bits.cpu(), ll.cpu()


def _top_per_owner(owner: torch.Tensor, ll: torch.Tensor, width: int) -> torch.Tensor:
    """The positions of each owner's ``width`` largest ``ll`` (ties: the earlier first),
    grouped by owner: owners in order, each one's largest first."""
    order = torch.sort(ll, descending=True, stable=True).indices
    order = order[torch.sort(owner[order], stable=True).indices]
    grouped = owner[order]
    rank = torch.arange(len(grouped), device=owner.device) - torch.searchsorted(grouped, grouped)
    return order[rank < width]


class PrefixTreeDecoder(MapDecoder):
    """Exact block and bitwise MAP of a feedback encoder: the likelihoods of all 2^k
    candidates from the whole :class:`PrefixTree`."""

    def __init__(self, encoder: Encoder, mdp: TabularMDP, seed: int = 0, budget: int = TREE_BYTES):
        super().__init__(encoder.spec.k, seed)
        self.tree = PrefixTree(encoder, mdp, None, budget)

    def log_likelihood(self, states: torch.Tensor) -> torch.Tensor:
        owner, bits, ll = self.tree.leaves(states)
        out = torch.full((states.shape[0], 2**self.k), -torch.inf, dtype=torch.float64)
        out[owner, (bits * bit_weights(self.k)).sum(1)] = ll  # leaf m at column m
        return out


BEAM_DECODERS = ("beam", "beam_bitwise")  # block and bitwise MAP over the beam's leaves


class BeamDecoder:
    """Near-MAP decoding of a learned code at any k: the :class:`PrefixTree` with only each
    received sequence's W most likely prefixes expanded per round. ``beam`` is the most
    likely leaf, ``beam_bitwise`` each bit's larger marginal over the leaves' posterior
    (normalised over the leaves). With W >= 2^(k - mu) every prefix is kept and both are
    exact prefix-tree MAP. Cost: rounds x W x 2^mu encoder rows per message (the encoder
    attends over tau + 1 rows at round tau); memory: about ``budget`` bytes of nodes."""

    def __init__(
        self,
        encoder: Encoder,
        mdp: TabularMDP,
        width: int,
        seed: int = 0,
        budget: int = TREE_BYTES,
    ):
        self.tree, self.k = PrefixTree(encoder, mdp, width, budget), encoder.spec.k
        self.block_gen = torch.Generator().manual_seed(seed)
        self.bitwise_gen = torch.Generator().manual_seed(seed + 1)

    def decode(self, states: torch.Tensor, rules=BEAM_DECODERS) -> dict[str, torch.Tensor]:
        B = states.shape[0]
        owner, bits, ll = self.tree.leaves(states)
        best = torch.full((B,), -torch.inf, dtype=torch.float64).scatter_reduce(
            0, owner, ll, "amax"
        )
        out = {}
        if "beam" in rules:  # the most likely leaf, ties at random
            noise = torch.rand(ll.shape, generator=self.block_gen, dtype=torch.float64)
            score = torch.where(ll == best[owner], noise, -1.0)
            top = torch.full((B,), -2.0, dtype=torch.float64).scatter_reduce(
                0, owner, score, "amax"
            )
            pick = (score == top[owner]).nonzero()[:, 0]
            # a sequence whose every prefix left the beam: bits at random
            out["beam"] = torch.randint(0, 2, (B, self.k), generator=self.block_gen)
            out["beam"][owner[pick]] = bits[pick]
        if "beam_bitwise" in rules:  # the posterior over the leaves, times a constant
            p = (ll - best[owner]).exp()[:, None]
            one = torch.zeros(B, self.k, dtype=torch.float64).index_add_(0, owner, p * bits)
            zero = torch.zeros(B, self.k, dtype=torch.float64).index_add_(0, owner, p * (1 - bits))
            out["beam_bitwise"] = decide_bits(zero, one, self.bitwise_gen)
        return out
