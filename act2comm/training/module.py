"""The Act2Comm LightningModule: Algorithm 1 (App. D), one iteration per training batch.

Each iteration, all rollouts start from the same slot states (continuous operation):

1. the main rollout: encode the messages round by round, quantize, play through the channel;
2. the critic's ``model.loss.s_in`` inner steps, on neighbours Z_k = Z + W_k, W_k ~ N(0, sigma_w^2),
   each labelled with the frozen decoder's logits of its own rollout (one batched decoder
   call for all s_in targets);
3. one encoder step on L_com + lambda L_cont through the frozen critic, the feedback taken
   from the main rollout (with ``model.loss.encoder=bound|search``, our addition, L_com is the
   rounds' union-Bhattacharyya bound of coder/bound.py instead, and step 2 is skipped);
4. ``model.optim.decoder_steps`` decoder steps (two in the paper), each on a fresh rollout of the
updated
   encoder;

then the slots advance to the end states of the last decoder rollout. Lightning's
``global_step`` counts optimizer steps, s_in + 3 per iteration in the paper's setting
(:func:`optimizer_steps`); budgets and
TensorBoard's x-axis are iterations.
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities import rank_zero_info

from act2comm.coder.build import Problem, networks
from act2comm.coder.chained import fitted_reward
from act2comm.coder.encoder import belief_map
from act2comm.coder.quantizer import hard_frequencies, quantize
from act2comm.coder.system import block_labels, labels_to_bits, message_blocks
from act2comm.coder.warm_start import fit_to_code
from act2comm.config import CONFIG_VERSION, REWARD_SLACK, ModelConfig, TrainConfig, as_dict
from act2comm.errors import Act2CommError
from act2comm.schemes.neural import NeuralScheme
from act2comm.training.lookahead import Lookahead
from act2comm.training.metrics import BitErrorRate, BlockErrorRate
from act2comm.training.strategies import (
    CommunicationLoss,
    ControlLoss,
    DecoderTail,
    LambdaSchedule,
    LearningRates,
    warm_start_code,
)


def optimizer_steps(model: ModelConfig, iterations: int) -> int:
    """Lightning steps in ``iterations`` Act2Comm iterations: per iteration s_in
    critic steps (none without the critic), one encoder step and the decoder steps (two in
    the paper); after ``tail.encoder_iterations`` (ours) the decoder steps alone."""
    critic = model.loss.s_in if model.loss.encoder == "critic" else 0
    decoder = model.optim.decoder_steps
    limit = model.tail.encoder_iterations
    full = iterations if limit is None else min(iterations, limit)
    return full * (critic + 1 + decoder) + (iterations - full) * decoder


class Act2CommModule(L.LightningModule):
    """Owns encoder, decoder and critic for ``problem`` (built once, from ``config.env`` and
    ``config.code``); ``config`` is the run's validated config, stored in the checkpoint as a
    plain dict, so a checkpoint alone rebuilds the run."""

    def __init__(self, config: TrainConfig, problem: Problem):
        super().__init__()
        self.save_hyperparameters({"config": as_dict(config), "config_version": CONFIG_VERSION})
        self.automatic_optimization = False
        self.config, model = config, config.model
        self.problem = problem
        self.mdp, self.spec, self.channel = problem.mdp, problem.spec, problem.channel
        self.settings = model
        pi = self.problem.target
        self.register_buffer("target", torch.tensor(pi, dtype=torch.float32))
        self.register_buffer("T", torch.tensor(self.mdp.T, dtype=torch.float32), persistent=False)
        self.register_buffer("r", torch.tensor(self.mdp.r, dtype=torch.float32), persistent=False)
        self.register_buffer("iteration", torch.tensor(0, dtype=torch.long))
        self.validated_at = -1  # the iteration of the last validation
        self.validation: dict = {}  # its numbers, saved with every checkpoint
        self.tail = DecoderTail(model.tail)  # the decoder-only phase (strategies.py)
        self.lam = LambdaSchedule(model.control, self.mdp.average_reward(pi))  # lambda
        self.com = CommunicationLoss(model.loss, model.search)  # L_com: critic, or the bound
        self.control = ControlLoss(
            model.control.of, model.loss.gamma, self.mdp.n_states, self.mdp.n_actions
        )
        self.encoder, self.decoder, self.critic = networks(problem, model.net, model.init.code)
        self.train_ber, self.train_bler = BitErrorRate(), BlockErrorRate()
        self.val_ber, self.val_bler = BitErrorRate(), BlockErrorRate()

    def scheme(self, seed: int = 0) -> NeuralScheme:
        """The coder as it stands, as a scheme (its networks, the target it trains towards)."""
        target = self.target.cpu().numpy()
        return NeuralScheme(self.problem, self.encoder, self.decoder, seed, target)

    def configure_optimizers(self):
        o, fused = self.settings.optim, self.settings.net.fast_path or None

        def make(params, lr):  # fast_path: torch's fused Adam, the same update in one kernel
            adam = torch.optim.Adam(params, lr=lr, fused=fused)
            return Lookahead(adam, k=o.lookahead_k, alpha=o.lookahead_alpha)

        optimizers = [
            make(self.critic.parameters(), o.lr_critic),
            make(self.encoder.parameters(), o.lr_encoder),
            make(self.decoder.parameters(), o.lr_decoder),
        ]
        rates = LearningRates(o, self.settings.tail, self.config.iterations, lambda: self.iteration)
        if rates.constant:  # the paper's setting
            return optimizers
        pairs = zip(optimizers, rates.factors(), strict=True)
        schedulers = [torch.optim.lr_scheduler.LambdaLR(o, f) for o, f in pairs]
        return optimizers, schedulers

    # --- one Act2Comm iteration -----------------------------------------------------------

    def training_step(self, bits: torch.Tensor, batch_idx: int) -> None:
        opt_critic, opt_encoder, opt_decoder = self.optimizers()
        data = self.trainer.datamodule  # the channel: it sends from the slots it holds
        message, labels = message_blocks(bits, self.spec), block_labels(bits, self.spec)
        i = int(self.iteration)
        if self.tail.starts(i):  # ours: from here on the decoder trains alone
            self.tail.restore(self.validation, self.encoder, self.decoder, opt_decoder.optimizer)
        main = data.send(self.encoder, message)

        logged = self._encoder_phase(opt_critic, opt_encoder, message, labels, main, data)
        if self.tail.starts(i) and self.tail.fresh_optimizer:
            opt_decoder.optimizer.reset()  # ours: the decoder polishes the fixed code afresh

        for _ in range(self.settings.optim.decoder_steps):  # App. D: two per encoder step
            sent = data.send(self.encoder, message)
            logits = self.decoder(sent.states)
            decoder_loss = F.cross_entropy(logits.flatten(0, 1), labels.flatten())
            self._step(opt_decoder, decoder_loss, "decoder")
        data.advance(sent.states[:, -1])
        stepped = self._stepped()  # before the count moves: this iteration's optimizers
        self.iteration += 1
        schedulers = self.lr_schedulers() or []  # critic, encoder, decoder (or none)
        for scheduler, used in zip(schedulers, stepped, strict=False):  # none: the paper's
            if used:  # once per iteration, if its optimizer stepped
                scheduler.step()

        reward = self.trainer.strategy.reduce(  # the mean over DDP's ranks (as one if not)
            self.channel.rewards(sent.states, sent.actions).mean(), reduce_op="mean"
        )
        self.lam.step(int(self.iteration), float(reward))
        decoded = labels_to_bits(logits.argmax(-1), self.spec)
        self.train_ber(decoded, bits)
        self.train_bler(decoded, bits)
        self.log_dict(
            {
                **logged,
                "train/ber": self.train_ber,
                "train/bler": self.train_bler,
                "train/reward": reward,
                "train/lam": self.lam(int(self.iteration)),
                "train/control_mse": self.control.hard(sent, self.target),
                "train/decoder_loss": decoder_loss.detach(),
                "step": self.iteration.float(),  # TensorBoard's x-axis: iterations
            },
            on_step=True,
            prog_bar=False,
        )
        self.log("ber", self.train_ber, prog_bar=True, on_step=True, logger=False)

    def _encoder_phase(self, opt_critic, opt_encoder, message, labels, main, data) -> dict:
        """Steps 2-3: the critic's inner steps and one encoder step (none after
        ``model.tail.encoder_iterations``, ours: the decoder then trains alone on a fixed code).
        Returns what they log."""
        if self.tail.decoder_only(int(self.iteration)):
            return {}
        logged = {}
        if self.com.uses_critic:
            logged["train/critic_loss"] = self._critic_steps(opt_critic, main.Z, data)
        self.toggle_optimizer(opt_encoder)  # the critic is frozen: no gradients for it
        Z = belief_map(self.encoder.beliefs(message, main.feedback, list(range(self.spec.rounds))))
        iteration = int(self.iteration)
        lam = self.lam(iteration)
        L_com, more = self.com(
            Z, labels, self.critic, self.encoder, self.T, self.r, message, main, lam, iteration
        )
        logged.update(more)
        L_cont = self.control(Z, main.states, self.target)
        self._step(opt_encoder, L_com + lam * L_cont, "encoder")  # L_all
        self.untoggle_optimizer(opt_encoder)
        return {**logged, "train/L_com": L_com.detach(), "train/L_cont": L_cont.detach()}

    def _stepped(self) -> tuple[bool, bool, bool]:
        """Which of the critic, encoder and decoder optimizers step this iteration."""
        encoder = not self.tail.decoder_only(int(self.iteration))
        return encoder and self.com.uses_critic, encoder, True

    def on_fit_start(self) -> None:
        """``model.init.code=simplex|random_code`` (ours): a fresh run's encoder first fits a
        designed round code (coder/warm_start.py); a resumed run (iteration > 0) keeps its
        restored weights."""
        init, seed = self.settings.init, self.config.seed
        if init.code is None or int(self.iteration) > 0:
            return
        pi = self.target.double().cpu()
        level = self.config.code.min_reward
        progress = self.config.trainer.enable_progress_bar
        code = warm_start_code(
            init, self.spec, self.mdp, pi, level, seed, progress, self.settings.net.chain_memory
        )
        adam = self.optimizers()[1].optimizer.inner  # the encoder's (inside Lookahead)
        agreement = fit_to_code(
            self.encoder,
            self.channel,
            code,
            steps=init.steps,
            batch=self.config.data.batch_size,
            seed=seed + 20_000,
            opt=adam,
            lr=init.lr or self.settings.optim.lr_encoder,
            progress=progress,
        )
        rank_zero_info(
            f"model.init.code={init.code}: {agreement:.4%} of the codeword entries agree"
        )
        if init.decoder:  # the chain decoder starts as the code's exact MAP
            self.decoder.score_code(code[0, 0].cpu(), torch.tensor(self.mdp.T))
        if init.search and level is not None:
            with torch.device("cpu"):  # the code's exact reward, on the CPU as its search
                reward = fitted_reward(code.cpu(), self.mdp)
            self.tail.keep_fitted(reward, level, agreement, self.encoder, self.decoder)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["lam_now"] = self.lam.value  # a resumed dual run goes on from its lambda
        checkpoint["validation"] = dict(self.validation)  # what best.ckpt was chosen by
        if self.tail.best:
            checkpoint["best_met"] = self.tail.best  # model.tail.start=best_met, on resume

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.lam.value = float(checkpoint.get("lam_now", self.settings.control.lam))
        self.validation = dict(checkpoint.get("validation", {}))
        self.tail.best = checkpoint.get("best_met", {})

    def _critic_steps(self, opt, Z: torch.Tensor, data) -> torch.Tensor:
        """s_in inner steps on neighbours of Z; their targets come from one batched rollout
        from the slots and one call of the frozen decoder."""
        K, (N, S, n) = self.settings.loss.s_in, Z.shape
        W = data.randn(K, N, S, n, device=Z.device) * float(np.sqrt(self.settings.loss.sigma_w2))
        Zk = Z[None] + W  # Z_k = Z + W_k, W_k ~ N(0, sigma_w^2)
        states = data.play(quantize(Zk.flatten(0, 1), self.mdp.n_actions))
        with torch.no_grad():
            Mk = self.decoder(states).reshape(K, N, self.spec.rounds, -1)  # frozen decoder
        for k in range(K):
            loss = F.mse_loss(self.critic(Zk[k]), Mk[k])  # L_cn
            self._step(opt, loss, "critic")
        return loss.detach()

    def _step(self, opt, loss: torch.Tensor, name: str) -> None:
        finite = bool(torch.isfinite(loss))
        # DDP: every rank stops when one rank's loss is not finite (the save ends in a
        # barrier, and a rank stopped alone left the others waiting)
        if not self.trainer.strategy.reduce_boolean_decision(finite, all=True):
            self._stop_on_nan(name, loss)
        opt.zero_grad()
        self.manual_backward(loss)
        opt.step()

    def _stop_on_nan(self, name: str, loss: torch.Tensor) -> None:
        path = f"{self.trainer.default_root_dir}/nonfinite.ckpt"
        self.trainer.save_checkpoint(path, weights_only=False)
        where = "" if not torch.isfinite(loss) else " (not finite on another DDP process)"
        raise Act2CommError(
            f"the {name} loss is {loss.item()}{where} at iteration {int(self.iteration)}; "
            f"checkpoint saved to {path}"
        )

    # --- validation: a fixed message set, hard rollouts -----------------------------------

    def on_validation_epoch_start(self) -> None:
        """The validation slots first send the evaluator's burn-in, not counted, so the
        validation reward is the long-run one, as the evaluator's is."""
        self.trainer.datamodule.start_validation(self.encoder, self._val_burn_in())
        self._val_reward, self._val_mse, self._val_freq = [], [], []

    def _val_burn_in(self) -> int:
        """The evaluator's burn-in per slot, computed at the first validation (not when the
        module is built: for a long block on a slowly mixing chain it takes a while)."""
        if not hasattr(self, "_burn_in"):
            self._burn_in = self.mdp.burn_in_messages(self.target.cpu().numpy(), self.spec.n)
        return self._burn_in

    def validation_step(self, bits: torch.Tensor, batch_idx: int) -> None:
        sent = self.trainer.datamodule.validation_send(
            self.encoder, message_blocks(bits, self.spec)
        )
        decoded = labels_to_bits(self.decoder(sent.states).argmax(-1), self.spec)
        self.val_ber(decoded, bits)
        self.val_bler(decoded, bits)
        self._val_reward.append(self.channel.rewards(sent.states, sent.actions).mean())
        self._val_mse.append(self.control.hard(sent, self.target))
        self._val_freq.append(hard_frequencies(sent.U, self.mdp.n_actions).mean(0))
        self.val_frequencies = torch.stack(self._val_freq).mean(0)  # f_U, for PolicyFigure
        self.log_dict({"val/ber": self.val_ber, "val/bler": self.val_bler}, on_epoch=True)

    def on_validation_epoch_end(self) -> None:
        reward = self.trainer.strategy.reduce(
            torch.stack(self._val_reward).mean(), reduce_op="mean"
        )
        ber, level = float(self.val_ber.compute()), self.config.code.min_reward
        validation = selection(int(self.iteration), ber, float(reward), level)
        if self.trainer.state.fn == TrainerFn.FITTING:  # a validate() after fit reports only:
            # the run's last and best-met validations (what a tail starts from) stay its own,
            # so a run extended later is the run that had the longer budget from the start
            self.validated_at, self.validation = int(self.iteration), validation
            self.tail.keep(validation, self.encoder, self.decoder)
        self.log_dict(
            {
                "val/reward": reward,
                "val/control_mse": torch.stack(self._val_mse).mean(),
                "val/select": validation["score"],
                "step": self.iteration.float(),
            },
            sync_dist=True,  # DDP: the mean over ranks (BER and BLER sync as torchmetrics)
        )


def selection(iteration: int, ber: float, reward: float, level: float | None) -> dict:
    """What ``best.ckpt`` minimises (``val/select``, ours): the validation BER where the
    validation reward meets the level V (``code.min_reward``) within REWARD_SLACK, and 1 + BER
    where it does not, so any checkpoint that meets V ranks above every one that does not.
    Without a level (lambda = 0 rows) it is the BER."""
    meets = level is None or reward >= level - REWARD_SLACK
    return {
        "iteration": iteration,
        "ber": ber,
        "reward": reward,
        "reward_level": level,
        "meets_reward": bool(meets),
        "score": ber if meets else 1.0 + ber,
    }
