"""Evaluate a trained Act2Comm checkpoint: ``python evaluate.py ckpt_path=PATH``.

Messages are sent back to back (continuous operation, SPEC 2) from ``batch_size`` independent
slots, each starting in the MDP's initial state, or each from the initial state
(``mode=reset``). The report carries BER and BLER with 95% intervals (messages as the
units), the reward with its interval, C(V) at the reward reached, the message count and the
provenance of the numbers.
"""

from __future__ import annotations

import hashlib
import math
import pickle
import platform
import subprocess
import time
import warnings
import zipfile
from pathlib import Path

import torch

import act2comm
from act2comm.baselines.random_code import RandomCode
from act2comm.coder.encoder import belief_map
from act2comm.coder.quantizer import hard_frequencies, quantize
from act2comm.coder.spec import CodeSpec
from act2comm.coder.system import labels_to_bits, message_blocks, transmit
from act2comm.coder.target import target_policy
from act2comm.envs import env_from_config
from act2comm.errors import Act2CommError, ConfigError
from act2comm.evaluation.map_decoder import CodebookDecoder, all_messages
from act2comm.evaluation.stats import ber_interval, clopper_pearson, mean_interval
from act2comm.theory import capacity, solve_optimum
from act2comm.training.module import Act2CommModule

DECODERS = ("neural", "ml", "ml_bitwise")
MODES = ("continuous", "reset")


def load_checkpoint(path: str | Path) -> tuple[Act2CommModule, dict]:
    """Rebuild the module from a checkpoint alone. Loads with ``weights_only=True``, so a
    file that would run code when unpickled is refused."""
    path = Path(path)
    if not path.is_file():
        raise Act2CommError(f"ckpt_path: no such checkpoint {path}")
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickles; we refuse them
            warnings.simplefilter("ignore")
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0]
        raise Act2CommError(f"ckpt_path: {path} refused by the safe loader ({first})") from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as e:
        raise Act2CommError(f"ckpt_path: cannot read {path} ({type(e).__name__})") from None
    config = ckpt.get("hyper_parameters", {}).get("config") if isinstance(ckpt, dict) else None
    if not isinstance(config, dict) or "state_dict" not in ckpt:
        raise Act2CommError(f"ckpt_path: {path} is not an act2comm checkpoint")
    module = Act2CommModule(config)
    module.load_state_dict(ckpt["state_dict"])
    return module.eval(), ckpt


class NeuralScheme:
    """A trained Act2Comm coder: encoder + quantizer to send; its neural decoder, or exact
    MAP over its codebook (``ml``: block, ``ml_bitwise``: bitwise) to decode."""

    def __init__(self, module: Act2CommModule, decoder: str = "neural", seed: int = 0):
        if decoder not in DECODERS:
            raise ConfigError(f"decoder must be one of {DECODERS}, got {decoder!r}")
        self.module, self.spec, self.mdp = module, module.spec, module.mdp
        self.channel, self.target = module.channel, module.target.numpy()
        self.decoder, self.map = decoder, None
        if decoder != "neural":
            self.map = CodebookDecoder(self.mdp, self._codebook(), self.spec.k, seed)

    @torch.no_grad()
    def _codebook(self) -> torch.Tensor:
        """U_m for all 2^k messages; only a Markov code has one (SPEC 2: a feedback code's
        codeword depends on the states, which needs the prefix-tree decoder)."""
        if self.module.encoder.feedback:
            raise ConfigError(
                "exact MAP decoding of a feedback code (the prefix-tree decoder) is not built "
                "yet; it works for Markov codes (model.feedback=false)"
            )
        bits = all_messages(self.spec.k)  # refuses k > 16
        enc = self.module.encoder
        z = enc.beliefs(message_blocks(bits, self.spec), None, list(range(self.spec.rounds)))
        return quantize(belief_map(z), self.mdp.n_actions)

    def send(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        m = self.module
        sent = transmit(m.encoder, m.channel, message_blocks(bits, self.spec), slots, gen)
        if self.map is None:
            decoded = labels_to_bits(m.decoder(sent.states).argmax(-1), self.spec)
        else:
            decoded = self.map.decode(sent.states, bitwise=self.decoder == "ml_bitwise")
        return sent.states, sent.actions, sent.U, decoded


@torch.no_grad()
def evaluate(scheme, n_messages: int, batch_size: int, seed: int, mode: str = "continuous") -> dict:
    """Send ``n_messages`` (rounded up to whole batches) with a scheme and measure.

    A scheme has ``spec``, ``mdp``, ``channel``, ``target`` (pi) and ``send(bits, slots,
    gen) -> (states, actions, codewords, decoded bits)``.
    """
    if n_messages <= 0 or batch_size <= 0:
        raise ConfigError("n_messages and batch_size must be > 0")
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}, got {mode!r}")
    spec, mdp = scheme.spec, scheme.mdp
    batch = min(batch_size, n_messages)
    rounds = math.ceil(n_messages / batch)
    gen = torch.Generator().manual_seed(seed)
    slots = torch.full((batch,), mdp.initial_state, dtype=torch.long)
    errors, slot_reward, freq = [], torch.zeros(batch), torch.zeros(mdp.n_states, mdp.n_actions)
    t0 = time.perf_counter()
    for _ in range(rounds):
        bits = torch.randint(0, 2, (batch, spec.k), generator=gen)
        states, actions, U, decoded = scheme.send(bits, slots, gen)
        errors.append((decoded != bits).sum(1))
        slot_reward += scheme.channel.rewards(states, actions).mean(1)
        freq += hard_frequencies(U, mdp.n_actions).sum(0)
        if mode == "continuous":
            slots = states[:, -1]
    seconds = time.perf_counter() - t0
    e = torch.cat(errors).numpy()
    N = len(e)
    reward_per_slot = (slot_reward / rounds).numpy()
    reward = float(reward_per_slot.mean())
    f_U = (freq / N).numpy()  # mean over messages of each codeword's f_U(x|s)
    bler_errors = int((e > 0).sum())
    v_star = solve_optimum(mdp).value
    cap = capacity(mdp, min(reward, v_star)).capacity_bits
    rate = float(spec.rate)
    return {
        "ber": float(e.sum() / (N * spec.k)),
        "ber_ci95": list(ber_interval(e, spec.k, seed=seed)),
        "bler": bler_errors / N,
        "bler_ci95": list(clopper_pearson(bler_errors, N)),
        "reward": reward,
        "reward_ci95": list(mean_interval(reward_per_slot)),
        "rate": rate,
        "k": spec.k,
        "n": spec.n,
        "capacity_bits_at_reward": cap,
        "rate_over_capacity": rate / cap if cap > 0 else None,  # None: C(V) = 0
        "policy_mse": float(((f_U - scheme.target) ** 2).mean()),
        "n_messages": N,
        "n_bits": N * spec.k,
        "messages_per_second": N / seconds,
        "mode": mode,
    }


def _versions() -> dict:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lightning": _version("lightning"),
        "act2comm": act2comm.__version__,
    }


def _point(config: dict, scheme: str) -> dict:
    """What defines the evaluated point, and where the numbers come from."""
    code, model = config["code"], config.get("model", {})
    return {
        "scheme": scheme,
        "lam": model.get("lam"),
        "mu": code["mu"],
        "feedback": model.get("feedback"),
        "target": code["target"],
        "min_reward": code.get("min_reward"),
        "git_sha": _git_sha(),
        "versions": _versions(),
        "config": config,
    }


def run_checkpoint(
    ckpt_path: str, n_messages: int, batch_size: int, seed: int, mode: str, decoder: str
) -> dict:
    """Evaluate a trained Act2Comm checkpoint."""
    module, _ = load_checkpoint(ckpt_path)
    report = evaluate(NeuralScheme(module, decoder, seed), n_messages, batch_size, seed, mode)
    digest = hashlib.sha256(Path(ckpt_path).read_bytes()).hexdigest()
    return {
        **report,
        "decoder": decoder,
        "seed": seed,
        "env": module.mdp.name,
        "checkpoint_sha256": digest,
        **_point(module.hparams.config, "act2comm"),
    }


def run_random_code(
    config: dict, n_messages: int, batch_size: int, seed: int, mode: str, decoder: str = "ml"
) -> dict:
    """Evaluate the random-coding baseline on the ``env`` and ``code`` of a config, decoded by
    block (``ml``) or bitwise (``ml_bitwise``) MAP."""
    if decoder not in ("ml", "ml_bitwise"):
        raise ConfigError(f"scheme=random_code decodes with ml or ml_bitwise, got {decoder!r}")
    mdp = env_from_config(config["env"])
    code = config["code"]
    spec = CodeSpec.create(code["k"], code["mu"], code["rate"])
    policy = target_policy(mdp, code["target"], code.get("min_reward"))
    report = evaluate(RandomCode(mdp, spec, policy, seed), n_messages, batch_size, seed, mode)
    return {
        **report,
        "decoder": "ml",
        "seed": seed,
        "env": mdp.name,
        "checkpoint_sha256": None,
        **_point(config, "random_code"),
    }


def _git_sha() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            check=True,
            timeout=10,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def format_table(report: dict) -> str:
    lo, hi = report["ber_ci95"]
    blo, bhi = report["bler_ci95"]
    rlo, rhi = report["reward_ci95"]
    rows = [
        ("env", report["env"]),
        ("rate R = k/n", f"{report['rate']:.4g} ({report['k']}/{report['n']})"),
        ("messages", f"{report['n_messages']} ({report['mode']})"),
        ("BER", f"{report['ber']:.3e}  [{lo:.3e}, {hi:.3e}]"),
        ("BLER", f"{report['bler']:.3e}  [{blo:.3e}, {bhi:.3e}]"),
        ("reward", f"{report['reward']:.4f}  [{rlo:.4f}, {rhi:.4f}]"),
        ("C(V) at that reward", f"{report['capacity_bits_at_reward']:.4f} bits/step"),
        ("R / C(V)", f"{report['rate_over_capacity'] or float('inf'):.3f}"),
        ("policy MSE (f_U vs pi)", f"{report['policy_mse']:.4g}"),
        ("messages / s", f"{report['messages_per_second']:.0f}"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
