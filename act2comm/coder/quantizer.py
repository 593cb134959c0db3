"""The quantizer (Sec. 5 (3b)) and the control loss's frequency estimate (Sec. 5 (4))."""

from __future__ import annotations

import torch

COUNT_ENTRIES = 1 << 22  # entries of U one comparison of hard_frequencies takes


def quantize(Z: torch.Tensor, n_actions: int) -> torch.Tensor:
    """U = floor(|X| sigmoid(Z)), clipped to |X| - 1 (eq. control_policy_eq; hard rounding as
    the paper, App. D "Quantizer")."""
    return torch.floor(n_actions * torch.sigmoid(Z)).clamp_(max=n_actions - 1).long()


def hard_frequencies(U: torch.Tensor, n_actions: int) -> torch.Tensor:
    """f_U(x|s): the frequency of action x in row s of each codeword U (B, S, n) -> (B, S, X),
    counted one action and a slice of messages at a time, so U may be of any integer type
    (the classical schemes keep it as int8) and nothing of 8 bytes an entry of U is made
    (torch's sum of a comparison makes one: 590 MB for Taxi's rules at batch 4096)."""
    counts = torch.empty(*U.shape[:2], n_actions, device=U.device)
    step = max(1, COUNT_ENTRIES // max(1, U[0].numel()))
    for rows in (slice(a, a + step) for a in range(0, U.shape[0], step)):
        for x in range(n_actions):
            counts[rows, :, x] = (U[rows] == x).sum(2)
    return counts.div_(U.shape[2])


def soft_actions(Z: torch.Tensor, n_actions: int, gamma: float) -> torch.Tensor:
    """Each entry's differentiable stand-in for the one-hot of U = quantize(Z): (...) -> (..., X).

    Gamma(x) = sigmoid(gamma (|X| sigmoid(Z) - x)) marks the entries with U >= x, so an
    entry's weight on action x is Gamma(x) - Gamma(x+1), with Gamma(0) = 1, Gamma(|X|) = 0.
    """
    a = n_actions * torch.sigmoid(Z)
    x = torch.arange(1, n_actions, dtype=Z.dtype, device=Z.device)
    above = torch.sigmoid(gamma * (a[..., None] - x))  # Gamma(1) ... Gamma(|X|-1)
    ones = torch.ones_like(a)[..., None]
    G = torch.cat([ones, above, torch.zeros_like(ones)], dim=-1)  # Gamma(0) ... Gamma(|X|)
    return G[..., :-1] - G[..., 1:]


def soft_frequencies(Z: torch.Tensor, n_actions: int, gamma: float) -> torch.Tensor:
    """The differentiable estimate f_hat(x|s) of f_U(x|s), (B, S, n) -> (B, S, X):
    f_hat(x|s) = (Gamma(x) - Gamma(x+1)) e^T / n (Gamma as in :func:`soft_actions`).

    Corrected form: the paper prints Gamma(x-1) - Gamma(x) over kR, off by one in x
    and with kR for the row length n = k/R.
    """
    return soft_actions(Z, n_actions, gamma).mean(dim=2)  # eq. for f_hat, Sec. 5 (4), corrected


def played_counts(
    A: torch.Tensor, states: torch.Tensor, n_states: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """What was actually played, pooled over a batch (our addition): ``A`` (B, n, X) holds
    the one-hot (or soft) action of each step and ``states`` (B, n) the state s_t it was
    played in. Returns the summed actions per state (S, X) and the visits per state (S,)."""
    visits = torch.nn.functional.one_hot(states, n_states).to(A.dtype)  # (B, n, S)
    return torch.einsum("bns,bnx->sx", visits, A), visits.sum(dim=(0, 1))


def played_mse(sums: torch.Tensor, visits: torch.Tensor, pi: torch.Tensor) -> torch.Tensor:
    """sum_s w(s) mean_x (f(x|s) - pi(x|s))^2: f(x|s) = sums / visits, the frequencies of
    the played actions, w(s) each state's share of the steps (unvisited states weigh 0)."""
    f = sums / visits.clamp_min(1)[:, None]
    w = visits / visits.sum()
    return (w[:, None] * (f - pi) ** 2).mean(dim=1).sum()
