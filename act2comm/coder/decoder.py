"""The Act2Comm decoder (Sec. 5 (3c), App. E): observed states -> block logits (l, 2^mu).

The states of each coding round form one input row; a linear layer, positional encoding and
L_r transformer layers give D_{L_r}, and a linear head the logits of each block.

Input: by default each step contributes its transition (s_t, s_{t+1}) -- the
receiver sees the whole sequence s_0 ... s_n, s_0 being where the last message ended. This
departs from the paper's literal states-only input, kept as ``model.net.decoder_input="states"``.
``model.net.decoder_input="pairs"`` (ours) embeds each step's transition as one pair: a learned
vector e(t, s_t, s_{t+1}) for step t of the round, summed over the round's steps (a linear layer on
the one-hot of (t, s_t, s_{t+1}), done as a lookup). A round's log-likelihood under each value v,
sum_t log T(s_{t+1} | s_t, u_v(s_t, t)), has exactly that form, where the concatenated one-hots
of s_t and s_{t+1} need the transformer's nonlinear layers to pair them. ``start_pairs``
(ours) adds the round's start state s_tau to the key, e(t, s_tau, s_t, s_{t+1}): the same form
for a code whose rules depend on the round's start (``model.init.by_start``); steps x |S|^3
vectors. ``chain_pairs`` (ours, for a chained code, ``model.init.chain``) makes each pair's
vector a score for every key (v_{tau-m}, ..., v_{tau-1}, v_tau) of the m =
``model.net.chain_memory`` blocks before and the block, so a round's row is the form of its
log-likelihood L_tau(key), and replaces the transformer by exact inference on the chain of
blocks (:func:`chain_posteriors`): the posterior of each block given every round, exact when
the scores are the code's log-likelihoods (a round code is the case L_tau(a, v) = L_tau(v)).
On an MDP of more than 32 states whose transitions reach few states (coder/support.py) the
keys run over the (s, s') pairs some action reaches, not all |S|^2 (Taxi: 3077 of 250000).
"""

from __future__ import annotations

import torch
from torch import nn

from act2comm.coder.layers import PositionalEncoding, StateFeatures, transformer
from act2comm.coder.spec import CodeSpec
from act2comm.config import DECODER_INPUTS
from act2comm.errors import ConfigError


class Decoder(nn.Module):
    def __init__(
        self,
        spec: CodeSpec,
        features: StateFeatures,
        d: int = 32,
        layers: int = 4,
        heads: int = 4,
        decoder_input: str = "transitions",
        pairs: torch.Tensor | None = None,
        memory: int = 1,
    ):
        super().__init__()
        if decoder_input not in DECODER_INPUTS:
            raise ConfigError(f"model.net.decoder_input must be one of {DECODER_INPUTS}")
        self.spec, self.features, self.input = spec, features, decoder_input
        steps, S = spec.steps_per_round, features.n_states
        self.chain = decoder_input == "chain_pairs"
        if self.chain:  # a row: the round's score of every key (blocks before, block)
            d = spec.n_symbols ** (memory + 1)
        # pairs: the sorted keys s |S| + s' of the transitions that can happen (None: all)
        self.register_buffer("pairs", pairs, persistent=False)
        if decoder_input.endswith("pairs"):  # a linear layer on one-hot keys, as a lookup
            starts = S if decoder_input == "start_pairs" else 1
            self.embed = nn.Embedding(steps * starts * self.n_pairs, d)
            nn.init.uniform_(self.embed.weight, -(steps**-0.5), steps**-0.5)  # sum: variance 1/3
        else:
            per_step = features.state_dim * (2 if decoder_input == "transitions" else 1)
            self.embed = nn.Linear(steps * per_step, d)
        if self.chain:  # exact inference in place of the transformer
            self.transformer = None
            return
        self.position = PositionalEncoding(d, spec.rounds)
        self.transformer = transformer(d, layers, heads)
        self.head = nn.Linear(d, spec.n_symbols)

    @property
    def n_pairs(self) -> int:
        S = self.features.n_states
        return S * S if self.pairs is None else len(self.pairs)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """states (N, n + 1), s_0 ... s_n -> logits M_hat (N, l, 2^mu)."""
        rows = self.round_rows(states)
        if self.chain:
            V = self.spec.n_symbols
            return chain_posteriors(rows.reshape(*rows.shape[:2], -1, V))
        return self.head(self.transformer(self.position(rows)))

    @torch.no_grad()
    def score_code(self, code: torch.Tensor, T: torch.Tensor, floor: float = -30.0) -> None:
        """chain_pairs: every score e(t, s, s')[key] set to log T(s' | s, C[key, s, t]) of the
        chained code C (V, ..., V, S, n) (ours, ``model.init.decoder``), at least ``floor``
        where T is 0: a round's row is then its log-likelihood L_tau(key), and the decoder the
        code's exact MAP when the encoder plays C."""
        S, steps = self.features.n_states, self.spec.steps_per_round
        keys = torch.arange(S * S) if self.pairs is None else self.pairs.cpu()
        src, dst = keys // S, keys % S
        log_T = T.log().clamp_min(floor)
        for t in range(steps):
            x = code[..., src, t]  # (V, ..., V, P): the action each key plays at s, step t
            scores = log_T[src, x, dst].flatten(0, -2).T  # (P, V^(m+1)), oldest block major
            rows = slice(t * self.n_pairs, (t + 1) * self.n_pairs)
            self.embed.weight[rows] = scores.to(self.embed.weight)

    def round_rows(self, states: torch.Tensor) -> torch.Tensor:
        """One embedded row per coding round: states (N, n + 1) -> (N, l, d)."""
        N, rounds, steps = states.shape[0], self.spec.rounds, self.spec.steps_per_round
        if self.input.endswith("pairs"):
            S = self.features.n_states
            place = torch.arange(steps, device=states.device)  # each step's place in its round
            key = place.repeat(rounds)[None]
            if self.input == "start_pairs":  # and the state its round started in
                key = key * S + states[:, :-1:steps].repeat_interleave(steps, 1)
            pair = states[:, :-1] * S + states[:, 1:]  # (N, n): s_t |S| + s_{t+1}
            if self.pairs is not None:  # its place among the pairs that can happen
                pair = torch.searchsorted(self.pairs, pair).clamp_max(len(self.pairs) - 1)
            pair = key * self.n_pairs + pair
            return self.embed(pair).reshape(N, rounds, steps, -1).sum(2)
        f = self.features.states
        x = f(states[:, 1:])
        if self.input == "transitions":
            x = torch.cat([f(states[:, :-1]), x], -1)
        return self.embed(x.reshape(N, rounds, -1))


def chain_posteriors(L: torch.Tensor) -> torch.Tensor:
    """log P(v_tau | every round) up to a constant per block, from the rounds' scores L (N, l,
    V^m, V) = log P(round tau | sigma_{tau-1}, v_tau), sigma_tau = (v_{tau-m+1}, ..., v_tau)
    the last m blocks (oldest most significant), the blocks uniform and sigma_0 = sigma_l
    (tail-biting: the first round is keyed by the last blocks). The forward-backward recursion
    on the cycle of blocks, one chain for each value c of sigma_l: alpha_0(c, .) and
    beta_l(c, .) are 0 at c (-inf elsewhere, in effect); with sigma = (o, u) split into its
    oldest block o and the rest u,

        alpha_tau(c, (u, v)) = logsumexp_o alpha_{tau-1}(c, (o, u)) + L_tau((o, u), v),
        beta_{tau-1}(c, (o, u)) = logsumexp_v L_tau((o, u), v) + beta_tau(c, (u, v)),

    and log P(v_tau = v) = logsumexp over c and sigma_tau ending in v of alpha_tau + beta_tau.
    m = 1 is the chain of pairs (block before, block). (N, l, V)."""
    N, rounds, H, V = L.shape
    L = L.reshape(N, rounds, V, H // V, V)  # (o, u, v)
    eye = torch.eye(H, dtype=torch.bool, device=L.device)
    impossible = torch.finfo(L.dtype).min / 8  # for -inf: a logsumexp over -inf alone has a
    # NaN gradient (m >= 2 has such sums in its first rounds); exp of it is 0 all the same
    start = torch.zeros(N, H, H, dtype=L.dtype, device=L.device).masked_fill(~eye, impossible)
    alpha, a = [], start  # (N, C, sigma)
    for tau in range(rounds):
        a = torch.logsumexp(a.reshape(N, H, V, -1, 1) + L[:, tau, None], dim=2).flatten(2)
        alpha.append(a)
    beta = [start]
    for tau in range(rounds - 1, 0, -1):
        b = beta[0].reshape(N, H, 1, -1, V)  # (c, u, v)
        beta.insert(0, torch.logsumexp(L[:, tau, None] + b, dim=-1).flatten(2))
    joint = torch.logsumexp(torch.stack(alpha, 1) + torch.stack(beta, 1), dim=2)  # (N, l, H)
    return torch.logsumexp(joint.reshape(N, rounds, -1, V), dim=2)
