"""The trained Act2Comm coder as a scheme: its networks, not the LightningModule that trained
them, so evaluation, the plug-in API and the demo need no training code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from act2comm.coder.build import Problem, networks, problem_from_config
from act2comm.coder.decoder import Decoder
from act2comm.coder.encoder import Encoder, belief_map
from act2comm.coder.quantizer import quantize
from act2comm.coder.system import labels_to_bits, message_blocks, transmit
from act2comm.config import BEAM_WIDTH
from act2comm.errors import Act2CommError
from act2comm.schemes.map_decoder import (
    BEAM_DECODERS,
    MAP_DECODERS,
    BeamDecoder,
    CodebookDecoder,
    MapDecoder,
    PrefixTreeDecoder,
    all_messages,
)
from act2comm.schemes.stored import read_checkpoint, stored_config

DECODERS = ("neural", *MAP_DECODERS, *BEAM_DECODERS)


class NeuralScheme:
    """A trained Act2Comm coder: encoder + quantizer to send; its neural decoder, or exact
    MAP (``ml``: block, ``ml_bitwise``: bitwise, k <= 16) over its codebook (a Markov code)
    or over the prefix tree of its candidates (a feedback code), or the same tree searched
    ``beam_width`` prefixes wide (``beam``, ``beam_bitwise``: any k) to decode. Its networks
    run on their device (a GPU, say); what it takes and hands back is on the CPU, as every
    scheme's."""

    decoders = DECODERS

    def __init__(
        self,
        problem: Problem,
        encoder: Encoder,
        decoder: Decoder,
        seed: int = 0,
        target: np.ndarray | None = None,
        beam_width: int = BEAM_WIDTH,
    ):
        """``target``: the policy pi as the run stored it (float32), else the problem's."""
        self.problem, self.encoder, self.decoder = problem, encoder, decoder
        self.spec, self.mdp, self.channel = problem.spec, problem.mdp, problem.channel
        self.target = problem.target.astype(np.float32) if target is None else target
        self.seed, self._map, self._beam = seed, None, None
        self.beam_width = beam_width

    @property
    def device(self) -> torch.device:
        return self.encoder.device

    @property
    def map_decoder(self) -> MapDecoder:
        """Built on first use: a Markov code enumerates its codebook once."""
        if self._map is None:
            if self.encoder.feedback:
                self._map = PrefixTreeDecoder(self.encoder, self.mdp, self.seed)
            else:
                self._map = CodebookDecoder(self.mdp, self.codebook(), self.spec.k, self.seed)
        return self._map

    @property
    def beam_decoder(self) -> BeamDecoder:
        if self._beam is None:
            self._beam = BeamDecoder(self.encoder, self.mdp, self.beam_width, self.seed)
        return self._beam

    @torch.no_grad()
    def codebook(self) -> torch.Tensor:
        """U_m for all 2^k messages of a Markov code: (2^k, S, n)."""
        bits = all_messages(self.spec.k)  # refuses k > 16
        rounds = list(range(self.spec.rounds))
        z = self.encoder.beliefs(message_blocks(bits, self.spec).to(self.device), None, rounds)
        return quantize(belief_map(z), self.mdp.n_actions).cpu()

    @torch.no_grad()
    def round_rules(self, bits: torch.Tensor, states: list, actions: list) -> torch.Tensor:
        """One message's decision rules for round tau = len(actions) / steps, given its bits
        (k,) and the states and actions so far (the plug-in transmitter): (S, steps)."""
        enc, steps, device = self.encoder, self.spec.steps_per_round, self.device
        tau = len(actions) // steps
        message = message_blocks(bits[None], self.spec).to(device)
        if enc.feedback:  # the blocks so far (a Markov encoder is run on the whole message,
            message = message[:, : tau + 1]  # rows after tau masked)
        feedback = torch.zeros(1, message.shape[1], enc.feedback_width, device=device)
        feedback[:, 0] = enc.first_feedback(torch.tensor(states[:1], device=device))  # C^(1)
        if enc.feedback:
            for j in range(1, tau + 1):  # row j: round j - 1's (s_t, x_t, s_{t+1})
                s = torch.tensor([states[(j - 1) * steps : j * steps + 1]], device=device)
                x = torch.tensor([actions[(j - 1) * steps : j * steps]], device=device)
                feedback[:, j] = enc.feedback_rows(s, x)
        z = enc.beliefs(message, feedback, [tau])
        return quantize(z[0, 0], self.mdp.n_actions).cpu()

    def transmit(self, bits: torch.Tensor, slots: torch.Tensor, gen: torch.Generator):
        message = message_blocks(bits, self.spec)
        return transmit(self.encoder, self.channel, message, slots, gen).to("cpu")

    @torch.no_grad()
    def decode(self, states: torch.Tensor, rules) -> dict[str, torch.Tensor]:
        out = {}
        if "neural" in rules:
            logits = self.decoder(states.to(self.device))
            out["neural"] = labels_to_bits(logits.argmax(-1), self.spec).cpu()
        exact = [r for r in rules if r in MAP_DECODERS]
        if exact:
            out.update(self.map_decoder.decode(states, exact))
        beam = [r for r in rules if r in BEAM_DECODERS]
        if beam:
            out.update(self.beam_decoder.decode(states, beam))
        return out


def load_coder(
    path: str | Path, seed: int = 0, device: str = "cpu", beam_width: int = BEAM_WIDTH
) -> tuple[NeuralScheme, dict]:
    """The coder of a checkpoint, from the checkpoint alone (its stored config and weights;
    read safely, :func:`read_checkpoint`), its networks on ``device``, and the checkpoint's
    contents."""
    ckpt = read_checkpoint(path)
    weights = ckpt["state_dict"]
    target = weights["target"].numpy() if "target" in weights else None  # as trained towards
    try:
        config = stored_config(ckpt)
        problem = problem_from_config(config.env, config.code, target)  # pi not solved again
        encoder, decoder, _ = networks(problem, config.model.net)
    except Act2CommError as e:
        raise Act2CommError(f"ckpt_path: {path}: its stored config is invalid ({e})") from None
    except (KeyError, TypeError, AttributeError, ValueError) as e:
        what = f"{type(e).__name__}: {e}"
        raise Act2CommError(f"ckpt_path: {path}: its stored config is invalid ({what})") from None
    try:
        for name, net in (("encoder", encoder), ("decoder", decoder)):
            prefix = f"{name}."
            net.load_state_dict(
                {k[len(prefix) :]: v for k, v in weights.items() if k.startswith(prefix)}
            )
    except RuntimeError:
        raise Act2CommError(f"ckpt_path: {path}: its weights do not fit its config") from None
    encoder, decoder = encoder.to(device).eval(), decoder.to(device).eval()
    return NeuralScheme(problem, encoder, decoder, seed, target, beam_width), ckpt
