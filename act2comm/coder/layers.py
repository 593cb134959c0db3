"""Building blocks shared by the encoder and decoder (App. E, Fig. 10b)."""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from act2comm.coder.attention import self_attention
from act2comm.config import STATE_REPRS
from act2comm.errors import ConfigError


class PositionalEncoding(nn.Module):
    """The sinusoidal positional encoding of Vaswani et al., added to (N, L, d) inputs."""

    def __init__(self, d: int, max_len: int):
        super().__init__()
        pos = torch.arange(max_len, dtype=torch.float32)[:, None]
        freq = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
        pe = torch.zeros(max_len, d)
        pe[:, 0::2] = torch.sin(pos * freq)
        pe[:, 1::2] = torch.cos(pos * freq)[:, : d // 2]
        self.register_buffer("pe", pe, persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.pe[: x.shape[1]]


class Transformer(nn.TransformerEncoder):
    """torch's post-norm transformer encoder (its parameters and checkpoints), run by
    :func:`post_norm_layer` when ``fast`` is set (``model.net.fast_path``, the default) and by
    torch's own layers otherwise (the reference). The two compute the same function; the
    coder's sequences have one row per coding round (4 at k = 12, mu = 3), where torch's
    attention (its fused kernel, or batched products and a softmax over 4 keys) spent more
    time than the layers' matrix products."""

    fast = True

    def forward(
        self,
        x: torch.Tensor,
        src_key_padding_mask: torch.Tensor | None = None,
        causal: bool = False,
    ):
        """x (N, L, d); keys ``src_key_padding_mask`` (N, L) left out; ``causal``: row i
        attends to rows 0..i only."""
        if not self.fast or x.device.type != "cpu":  # the compiled loop is for the CPU
            mask = nn.Transformer.generate_square_subsequent_mask(x.shape[1]) if causal else None
            return super().forward(
                x,
                mask=None if mask is None else mask.to(x.device),
                src_key_padding_mask=src_key_padding_mask,
                is_causal=causal,
            )
        for layer in self.layers:
            x = post_norm_layer(layer, x, src_key_padding_mask, causal)
        return x

    def next_row(self, x: torch.Tensor, cache: list[torch.Tensor], t: int) -> torch.Tensor:
        """The causal transformer's output at row t, from its input there, x (N, d), and
        every layer's keys and values of rows 0..t - 1 (``cache``: one (N, L, 2d) tensor a
        layer; row t is written here): the row ``forward(..., causal=True)`` gives, at the cost
        of one row rather than t + 1."""
        N, d = x.shape
        for layer, keys_values in zip(self.layers, cache, strict=True):
            attention = layer.self_attn
            heads = attention.num_heads
            qkv = F.linear(x, attention.in_proj_weight, attention.in_proj_bias)
            q, kv = qkv[:, :d], qkv[:, d:]
            keys_values[:, t] = kv
            k, v = keys_values[:, : t + 1].view(N, t + 1, 2, heads, -1).permute(2, 0, 3, 1, 4)
            o = F.scaled_dot_product_attention(q.view(N, heads, 1, -1), k, v).reshape(N, d)
            x = layer.norm1(x + attention.out_proj(o))
            x = layer.norm2(x + layer.linear2(F.relu(layer.linear1(x))))
        return x


def post_norm_layer(
    layer: nn.TransformerEncoderLayer,
    x: torch.Tensor,
    hidden: torch.Tensor | None,
    causal: bool = False,
) -> torch.Tensor:
    """One encoder layer (Vaswani et al.): x = LN(x + MHA(x)), x = LN(x + FF(x)), FF =
    W_2 relu(W_1 x), attention over keys not ``hidden`` (N, L) (and, ``causal``, not after the
    query) -- torch's TransformerEncoderLayer (post-norm, ReLU, no dropout) written out on its
    parameters, the attention as one compiled loop (coder/attention.py) and the ReLU in place
    (the first feed-forward product's output is not needed for its gradient)."""
    attention = layer.self_attn
    qkv = F.linear(x, attention.in_proj_weight, attention.in_proj_bias)  # (N, L, 3d)
    o = self_attention(qkv, attention.num_heads, hidden, causal)  # (N, L, d), compiled
    x = layer.norm1(x + attention.out_proj(o))
    return layer.norm2(x + layer.linear2(F.relu(layer.linear1(x), inplace=True)))


def transformer(d: int, layers: int, heads: int) -> Transformer:
    """L transformer layers of width d, feed-forward 4d (torch's default 2048 would
    make the decoder ten times the paper's size), no dropout."""
    layer = nn.TransformerEncoderLayer(
        d, heads, dim_feedforward=4 * d, dropout=0.0, batch_first=True
    )
    return Transformer(layer, layers, enable_nested_tensor=False)


def mlp(n_in: int, d: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, d), nn.ReLU(), nn.Linear(d, d))


class StateFeatures(nn.Module):
    """How a state (and an action) enters a network: its ``index`` as one number (the
    paper's c_t = [s_t, x_t, s_{t+1}]), a ``onehot`` vector, or the environment's ``vector``
    representation (App. D, "Vector Representation of States and Actions")."""

    def __init__(self, repr_: str, n_states: int, n_actions: int, vectors: np.ndarray | None):
        super().__init__()
        if repr_ not in STATE_REPRS:
            raise ConfigError(f"model.net.state_repr must be one of {STATE_REPRS}, got {repr_!r}")
        if repr_ == "vector" and vectors is None:
            raise ConfigError("model.net.state_repr=vector: this environment has no state vectors")
        self.repr, self.n_states, self.n_actions = repr_, n_states, n_actions
        table = torch.tensor(vectors if repr_ == "vector" else np.zeros((n_states, 1)))
        self.register_buffer("table", table.float(), persistent=False)

    @property
    def state_dim(self) -> int:
        return {"index": 1, "onehot": self.n_states, "vector": self.table.shape[1]}[self.repr]

    @property
    def action_dim(self) -> int:
        return self.n_actions if self.repr == "onehot" else 1

    def states(self, s: torch.Tensor) -> torch.Tensor:
        if self.repr == "index":
            return s.float()[..., None]
        if self.repr == "onehot":
            return nn.functional.one_hot(s, self.n_states).float()
        return self.table[s]

    def actions(self, x: torch.Tensor) -> torch.Tensor:
        if self.repr == "onehot":
            return nn.functional.one_hot(x, self.n_actions).float()
        return x.float()[..., None]
