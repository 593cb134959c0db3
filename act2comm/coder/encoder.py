"""The Act2Comm encoder (Sec. 5 (2)-(3a), App. E): message and feedback blocks -> belief map Z.

At coding round tau the encoder sees the message blocks B^(tau) = [2b_1 - 1; ...; 2b_tau - 1]
and the feedback blocks C^(tau), whose row j holds (s_t, x_t, s_{t+1}) of round j - 1 (zeros
for j = 1; ours, ``model.net.start_feedback``: C^(1) holds the message's start state in its last
slot, as if a round had ended there); an MLP embeds each, the two are concatenated, projected,
position-encoded and passed through L_t transformer layers; the last row gives z^(tau) in
R^{|S| mu / R}.

``previous_block`` (ours, ``model.net.previous_block``, for the tail-biting chained codes of
coder/chained.py): row tau's message part is [2b_tau - 1; 2b_{tau-1} - 1; ...; 2b_{tau-m} - 1],
m = ``model.net.chain_memory`` blocks before it counted round the cycle (b_l before b_1), so
round 1 already sees the last block; the encoder is then run on whole messages only.

``attention="prefix"`` (the paper) runs the transformer on rows 1..tau for each tau, so a
message of l rounds costs l (l + 1) / 2 rows. ``attention="causal"`` (ours,
``model.net.encoder_attention``) lets each row attend to itself and the rows before it only: row
tau's output then depends on rows 1..tau alone, as the code needs, and one pass over the l rows
gives every z^(tau) -- a different function of the same parameters (a prefix-trained encoder is
not a causal one), trained on l rows a message where the prefix encoder takes l^2 (32 rounds
at k = 128, mu = 4), and sent round by round from cached keys and values (one row a round).
"""

from __future__ import annotations

import torch
from torch import nn

from act2comm.coder.layers import PositionalEncoding, StateFeatures, mlp, transformer
from act2comm.coder.spec import CodeSpec


def previous_blocks(blocks: torch.Tensor, j: int = 1) -> torch.Tensor:
    """The block j before each block, counted round the cycle (tail-biting: the last block is
    the one before the first): (N, l, ...) -> (N, l, ...), for block values (N, l) or +-1 rows
    (N, l, mu) (the key of a chained code, coder/chained.py, and the rest of a
    ``previous_block`` encoder's message rows)."""
    return blocks.roll(j, dims=1)


class Encoder(nn.Module):
    def __init__(
        self,
        spec: CodeSpec,
        n_states: int,
        features: StateFeatures,
        d: int = 32,
        layers: int = 2,
        heads: int = 4,
        feedback: bool = True,
        start_feedback: bool = False,
        attention: str = "prefix",
        memory: int = 0,
    ):
        super().__init__()
        self.spec, self.n_states, self.feedback = spec, n_states, feedback
        self.causal = attention == "causal"
        self.start_feedback, self.memory = start_feedback, memory  # memory: blocks before
        self.features = features
        self.message_mlp = mlp(spec.mu * (1 + memory), d)
        width = d
        # one round's feedback rows c_t = [s_t, x_t, s_{t+1}], flattened
        self.feedback_width = spec.steps_per_round * (2 * features.state_dim + features.action_dim)
        if feedback:
            self.feedback_mlp = mlp(self.feedback_width, d)
            width = 2 * d
        self.project = nn.Linear(width, d)
        self.position = PositionalEncoding(d, spec.rounds)
        self.transformer = transformer(d, layers, heads)
        self.head = nn.Linear(d, n_states * spec.steps_per_round)

    @property
    def device(self) -> torch.device:
        """Where the encoder's parameters are (transmit runs it there)."""
        return self.head.weight.device

    def feedback_rows(self, s: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """One round's feedback c_t = [s_t, x_t, s_{t+1}], t in the round, flattened:
        states (N, steps + 1), actions (N, steps) -> (N, steps * per_step)."""
        f = self.features
        c = torch.cat([f.states(s[:, :-1]), f.actions(x), f.states(s[:, 1:])], dim=-1)
        return c.flatten(1)

    def first_feedback(self, s0: torch.Tensor) -> torch.Tensor:
        """C^(1) for messages starting in states s0 (N,): 0 (the paper), or with
        ``model.net.start_feedback`` the start state's features in the slot of a round's last
        s_{t+1} (ours), zeros elsewhere. (N, steps * per_step)."""
        rows = torch.zeros(s0.shape[0], self.feedback_width, device=s0.device)
        if self.start_feedback:
            rows[:, -self.features.state_dim :] = self.features.states(s0)
        return rows

    def rows(self, message: torch.Tensor, feedback: torch.Tensor | None) -> torch.Tensor:
        """The embedded rows before the positional encoding: message (N, L, mu) in +-1 and
        feedback (N, L, steps * per_step) -> (N, L, d)."""
        if self.memory:  # [b_tau; b_{tau-1}; ...], b_l before b_1: needs every block
            if message.shape[1] != self.spec.rounds:
                raise ValueError("an encoder with previous_block runs on whole messages only")
            before = [previous_blocks(message, j) for j in range(1, self.memory + 1)]
            message = torch.cat([message, *before], dim=-1)
        h = self.message_mlp(message)
        if self.feedback:
            h = torch.cat([h, self.feedback_mlp(feedback)], dim=-1)
        return self.project(h)

    def beliefs(
        self, message: torch.Tensor, feedback: torch.Tensor | None, rounds: list[int]
    ) -> torch.Tensor:
        """z^(tau) for each tau in ``rounds`` (0-based).

        message (N, L, mu) in +-1 and feedback (N, L, steps * per_step) hold rows 0..L-1; the
        encoder at round tau attends over rows 0..tau only (later rows are masked), exactly as
        if it were run on the prefix. Returns (N, len(rounds), |S|, mu / R).
        """
        taus = torch.as_tensor(rounds, device=message.device)
        if self.causal:  # one pass: row tau sees rows 0..tau
            last = max(rounds) + 1
            h = self.position(self.rows(message[:, :last], _rows(feedback, last)))
            h = self.transformer(h, causal=True)[:, taus]
            return self.head(h).reshape(len(h), len(rounds), self.n_states, -1)
        h = self.position(self.rows(message, feedback))  # F_0
        N, L, d = h.shape
        hidden = torch.arange(L, device=h.device)[None, :] > taus[:, None]  # keys after tau
        h = h[:, None].expand(N, len(rounds), L, d).reshape(-1, L, d)
        h = self.transformer(h, src_key_padding_mask=hidden.repeat(N, 1))  # F_{L_t}
        h = h.reshape(N, len(rounds), L, d)[:, torch.arange(len(rounds), device=h.device), taus]
        return self.head(h).reshape(N, len(rounds), self.n_states, self.spec.steps_per_round)

    def round_by_round(self, n: int) -> list[torch.Tensor] | None:
        """What :meth:`round_belief` keeps between the rounds of n messages: every layer's
        keys and values (causal), nothing (prefix: each round runs the whole prefix)."""
        if not self.causal:
            return None
        d, rounds = self.head.in_features, self.spec.rounds
        return [self.head.weight.new_empty((n, rounds, 2 * d)) for _ in self.transformer.layers]

    def round_belief(
        self,
        message: torch.Tensor,
        feedback: torch.Tensor | None,
        tau: int,
        cache: list[torch.Tensor] | None,
    ) -> torch.Tensor:
        """z^(tau), (N, |S|, mu / R), from rows 0..tau of message and feedback (later rows may
        be unset), the rounds before tau having been asked in turn with the same ``cache``
        (:meth:`round_by_round`): the same numbers as :meth:`beliefs` at [tau]."""
        if cache is None:
            return self.beliefs(message[:, : tau + 1], _rows(feedback, tau + 1), [tau])[:, 0]
        x = self.rows(message[:, tau], None if feedback is None else feedback[:, tau])
        h = self.transformer.next_row(x + self.position.pe[tau], cache, tau)
        return self.head(h).reshape(len(h), self.n_states, -1)


def _rows(feedback: torch.Tensor | None, last: int) -> torch.Tensor | None:
    return None if feedback is None else feedback[:, :last]


def belief_map(z: torch.Tensor) -> torch.Tensor:
    """Z = [z^(1); ...; z^(l)] reshaped to |S| x n: (N, l, S, steps) -> (N, S, l * steps)."""
    N, rounds, S, steps = z.shape
    return z.permute(0, 2, 1, 3).reshape(N, S, rounds * steps)
