"""The memory a training run will take, counted before any of it is allocated: its batch, its
networks with their optimizer state, the search loss's pair kernels and the code search's
gains. A run that will not fit is refused with one line naming the largest part and the
setting that shrinks it."""

from __future__ import annotations

import os

import torch

from act2comm.coder.build import Problem, networks
from act2comm.coder.chained import chain_bytes
from act2comm.coder.support import Edges, search_bytes, search_form
from act2comm.config import GPU_ACCELERATORS, TrainConfig
from act2comm.errors import ConfigError

# what shrinks each part
SETTINGS = {
    "batch": "data.batch_size",
    "networks": "model.net.d or model.net.decoder_input",
    "search loss": "model.search.messages",
    "code search": "code.mu",
    "chained code search": "code.mu or model.net.chain_memory",
}


def run_bytes(problem: Problem, config: TrainConfig) -> dict[str, int]:
    """About the peak bytes of each part of a training run (float32 networks, float64 search):

    * batch: the critic's s_in neighbour maps and their rollouts, (s_in + 2) B |S| n entries of
      belief map, noise and codeword, and the one-hot decoder inputs B (n + 1) |S|;
    * networks: 20 bytes a parameter (weights, gradients, Adam's two moments, Lookahead's
      slow copy), counted on the meta device;
    * search loss (``model.loss.encoder=bound|search``): one round's pair kernels and flip
      gains for ``model.search.messages`` messages (coder/support.py: search_bytes);
    * code search (``model.init.search``): one evaluation of the gains, and with
      ``model.init.chain`` one of the chained search's at ``model.net.chain_memory``
      (coder/chained.py: chain_bytes)."""
    spec, mdp, model = problem.spec, problem.mdp, config.model
    S, n, V, n_r = mdp.n_states, spec.n, spec.n_symbols, spec.steps_per_round
    B = max(config.data.batch_size, config.data.val_batch_size)
    K = model.loss.s_in if model.loss.encoder == "critic" else 1
    with torch.device("meta"):
        nets = networks(problem, model.net, model.init.code)
    parameters = sum(p.numel() for net in nets for p in net.parameters())
    parts = {"batch": B * S * n * (16 * (K + 2) + 64), "networks": 20 * parameters}
    T = search_form(torch.tensor(mdp.T))
    if model.loss.encoder in ("bound", "search"):
        N = model.search.messages or config.data.batch_size
        parts["search loss"] = search_bytes(N, V, n_r, T, 4, grad=True)
    if model.init.code == "random_code" and model.init.search:
        starts = S if model.init.by_start else 1
        parts["code search"] = search_bytes(starts, V, n_r, T, 8, grad=False)
    if model.init.code == "random_code" and model.init.chain:
        G, memory = Edges.of(torch.tensor(mdp.T)), model.net.chain_memory
        parts["chained code search"] = chain_bytes(V, n_r, G, memory)
    return parts


def check_memory(problem: Problem, config: TrainConfig) -> dict[str, int]:
    """Refuse, before anything is allocated, a run whose parts (:func:`run_bytes`) would not
    fit in the memory available; returns the parts."""
    parts = run_bytes(problem, config)
    need, gpu = sum(parts.values()), config.trainer.accelerator in GPU_ACCELERATORS
    have = available_memory(gpu)
    if have is not None and need > have:
        largest = max(parts, key=parts.get)
        raise ConfigError(
            f"this run needs about {gib(need)} ({describe(parts)}) for {problem.mdp.n_states} "
            f"states, more than the {gib(have)} available{' on the GPU' if gpu else ''}: "
            f"the {largest} is largest, lower {SETTINGS[largest]}"
        )
    return parts


def describe(parts: dict[str, int]) -> str:
    return ", ".join(f"{name} {gib(size)}" for name, size in parts.items())


def gib(size: int) -> str:
    """A size in GiB, or in MiB below 1 GiB."""
    return f"{size / 2**30:.1f} GiB" if size >= 2**30 else f"{size / 2**20:.0f} MiB"


def resident_bytes() -> int:
    """This process's resident memory now (Linux; 0 where unknown): torch and the package
    loaded, which a run's parts come on top of."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


def available_memory(gpu: bool = False) -> int | None:
    """Bytes of memory available to new allocations where the networks run: the GPU's
    (``gpu``, CUDA) or the host's (Linux); None where unknown."""
    if gpu:
        return torch.cuda.mem_get_info()[0] if torch.cuda.is_available() else None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None
