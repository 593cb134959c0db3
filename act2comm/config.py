"""The one typed schema of ``train.py`` and ``evaluate.py`` (Hydra structured configs): every
setting's type, default and allowed values, written once here and registered in Hydra's
ConfigStore, where ``conf/train.yaml`` and ``conf/evaluate.yaml`` compose them with the
environments and experiments. Also the one place that upgrades an older checkpoint's config
(:func:`upgrade`) and the small helpers on nested config dicts that resuming shares.

Checked before any work (:func:`validate`): a bad value is a ``ConfigError`` naming the key
(``error: code.k must be an integer, got 'abc'``); nothing is truncated (``data.batch_size=2.5``
is refused). Booleans are read as OmegaConf reads them (true/false, yes/no, on/off).
"""

from __future__ import annotations

import copy
import difflib
import math
import os
from dataclasses import FrozenInstanceError, dataclass, field, fields, is_dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, get_type_hints

from hydra.core.config_store import ConfigStore
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError

from act2comm.errors import ConfigError

CONF_DIR = Path(__file__).resolve().parent / "conf"  # Hydra's configs, shipped in the package
# ${pid:} in the run folders' names (conf/train.yaml): two runs started in the same second
# get folders of their own; cached, so every job of a sweep resolves the parent's value
OmegaConf.register_new_resolver("pid", os.getpid, replace=True, use_cache=True)


def group_options(group: str) -> list[str]:
    """The options of the config group ``group`` (``env``, ``experiment/paper``): its files,
    and the typed configs registered in it (``trainer=cpu``)."""
    files = {path.stem for path in (CONF_DIR / group).glob("*.yaml")}
    stored = ConfigStore.instance().repo.get(group, {})  # {name.yaml: node}; {} if none
    return sorted(files | {name.removesuffix(".yaml") for name in stored})


def _help_groups(*groups: str) -> str:
    """The ``--help`` lines of the groups an app uses (conf/train.yaml, conf/evaluate.yaml):
    Hydra's own list shows every group of the folder, which the two apps share."""
    return "\n".join(f"{group}: {', '.join(group_options(group))}" for group in groups)


OmegaConf.register_new_resolver("help_groups", _help_groups, replace=True)
REWARD_SLACK = 0.02  # a reward level V counts as met by a reward >= V - this (zoo, best.ckpt)

MODES = ("continuous", "reset")
STATE_REPRS = ("index", "onehot", "vector")
DECODER_INPUTS = ("transitions", "states", "pairs", "start_pairs", "chain_pairs")
ENCODER_ATTENTIONS = ("prefix", "causal")
ENCODER_LOSSES = ("critic", "bound", "search")
SCHEMES = ("act2comm", "random_code", "posterior_matching")
BEAM_WIDTH = 16  # decoder=beam: prefixes kept per received sequence and round


def setting(default, low=None, high=None, *, above=None, choices=None):
    """A field with its allowed values: ``low <= value <= high``, ``value > above``, or one
    of ``choices``; numbers must be finite. A mutable default is copied per config."""
    meta = {"low": low, "high": high, "above": above, "choices": choices}
    if isinstance(default, dict | list):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def _check_fields(config, prefix: str) -> None:
    """Each field of the dataclass instance ``config`` against its :func:`setting`."""
    for f in fields(config):
        value, key, meta = getattr(config, f.name), f"{prefix}{f.name}", f.metadata
        if value is None or not meta:
            continue
        if meta["choices"] is not None and value not in meta["choices"]:
            raise ConfigError(f"{key} must be one of {meta['choices']}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{key} must be a finite number, got {value!r}")
        low, high, above = meta["low"], meta["high"], meta["above"]
        if above is not None and not value > above:
            raise ConfigError(f"{key} must be > {above}, got {value!r}")
        if low is not None and value < low:
            raise ConfigError(f"{key} must be >= {low}, got {value!r}")
        if high is not None and value > high:
            raise ConfigError(f"{key} must be <= {high}, got {value!r}")


class _Checked:
    """A dataclass whose fields are checked when OmegaConf builds it (:func:`validate`), and
    frozen from then on: a validated config is read, never changed (``dataclasses.replace``
    makes a changed copy, checked again)."""

    _prefix = ""

    def __post_init__(self) -> None:
        _check_fields(self, self._prefix)
        self.check()
        object.__setattr__(self, "_frozen", True)

    def __setattr__(self, name: str, value) -> None:
        if getattr(self, "_frozen", False):
            raise FrozenInstanceError(f"cannot assign to field {name!r}: the config is frozen")
        object.__setattr__(self, name, value)

    def check(self) -> None:
        """Checks across fields (none by default)."""


@dataclass
class CodeConfig(_Checked):
    _prefix = "code."
    k: int = setting(12, 1)  # message bits
    mu: int = setting(3, 1)  # bits per block: a coding round sends 2^mu values
    rate: Any = "1/3"  # R = k / n, a fraction (1/3) or a decimal
    target: Any = "optimal"  # the policy the code aims at: optimal (pi*) | capacity (pi*_V,
    # with min_reward V) | a policy file (.npy, .json, .yaml) | a matrix [[...], ...] (S x X)
    min_reward: float | None = setting(None)  # V: the reward level of the trade-off


@dataclass
class NetConfig(_Checked):
    """The networks (the paper's App. E sizes) and what they see."""

    _prefix = "model.net."
    d: int = setting(32, 1)  # the encoder's width
    decoder_d: int | None = setting(None, 1)  # the decoder's width (null: d, or 2^(mu+1)
    # where wider: a round's row carries the scores of its 2^mu values)
    encoder_layers: int = setting(2, 1)  # L_t
    decoder_layers: int = setting(4, 1)  # L_r
    heads: int = setting(4, 1)
    critic_hidden: int = setting(48, 1)
    fast_path: bool = True  # the transformers written out with a compiled attention, and
    # fused Adam | false: torch's own layers and Adam, the reference (the same function)
    feedback: bool = True  # false: the Markov variant (message blocks only)
    start_feedback: bool = False  # true: the first round's feedback C^(1) holds the state the
    # message starts in, where the paper's is 0 (ours), so every round's rules may depend on
    # the round's start state (needs feedback)
    previous_block: bool = False  # true: each message row also carries the block before it,
    # the last block's in the first row (ours; the key of a tail-biting chained code,
    # init.chain; a Markov encoder with prefix attention, run on whole messages)
    chain_memory: int = setting(1, 1)  # the blocks before each round that a chained code
    # keys the round on (init.chain), previous_block rows carry and chain_pairs scores:
    # 1: block tau - 1 | 2: blocks tau - 2 and tau - 1 (V^(m+1) keys a round)
    encoder_attention: str = setting("prefix", choices=ENCODER_ATTENTIONS)  # prefix: round
    # tau's rules from the encoder run on rows 1..tau (the paper) | causal: one pass, each row
    # attending to the rows before it (ours; rounds times cheaper for long messages)
    decoder_input: str = setting("transitions", choices=DECODER_INPUTS)  # transitions
    # (s_t, s_{t+1}) | states (the paper's literal input) | pairs: a learned vector per (step
    # of the round, s_t, s_{t+1}), summed over the round (ours; the form of a round's
    # log-likelihood) | start_pairs: keyed by the round's start state too (for init.by_start)
    # | chain_pairs: a score per (block before, block) and exact inference on the chain of
    # blocks in place of the transformer (for init.chain)
    state_repr: str = setting("onehot", choices=STATE_REPRS)  # how states (and actions) enter
    # the networks: onehot | index (the paper's literal scalar indices) | vector ([board, ball])

    def check(self) -> None:
        for width in ("d", "decoder_d"):
            value = getattr(self, width)
            if value and value % self.heads:
                raise ConfigError(
                    f"model.net.heads must divide model.net.{width}, got {width} = {value}, "
                    f"heads = {self.heads}"
                )
        if self.start_feedback and not self.feedback:
            raise ConfigError("model.net.start_feedback=true needs model.net.feedback=true")
        if self.previous_block and (self.feedback or self.encoder_attention != "prefix"):
            raise ConfigError(
                "model.net.previous_block=true needs model.net.feedback=false and "
                "model.net.encoder_attention=prefix (its rules depend on the whole message)"
            )


@dataclass
class LossConfig(_Checked):
    """L_com of the encoder step and its critic (Sec. 5, App. D)."""

    _prefix = "model.loss."
    encoder: str = setting("critic", choices=ENCODER_LOSSES)  # critic (the paper) | bound:
    # the gradient of the rounds' union-Bhattacharyya bound on BER from the known T | search:
    # greedy flips on that bound, fitted by the encoder (both ours, no critic: coder/bound.py)
    gamma: float = setting(50.0, above=0.0)  # temperature of f_hat
    bound_gamma: float = setting(5.0, above=0.0)  # bound: temperature of the soft actions
    s_in: int = setting(20, 1)  # critic inner steps per iteration
    sigma_w2: float = setting(0.1, 0.0)  # variance of the critic's neighbour noise


@dataclass
class ControlConfig(_Checked):
    """lambda, the weight of the control loss L_cont in L_all = L_com + lambda L_cont."""

    _prefix = "model.control."
    lam: float = setting(0.0, 0.0)  # lambda
    of: str = setting("codeword", choices=("codeword", "played"))  # L_cont on the codeword
    # rows f_U (the paper) | played: on the actions played
    update: str = setting("none", choices=("none", "dual"))  # none (the paper) | dual: lambda
    # follows the reward (log-lambda += dual_lr (V(pi) - reward) per iteration, after warmup)
    dual_lr: float = setting(0.5, 0.0)
    lam_min: float = setting(1.0e-3, above=0.0)  # the floor of the dual lambda (<= lam)
    warmup: int = setting(0, 0)  # iterations over which lambda ramps up from 0 (0: none)

    def check(self) -> None:
        if self.update == "dual" and not (self.lam > 0 and self.dual_lr > 0):
            raise ConfigError(
                "model.control.update=dual needs model.control.lam > 0 and "
                "model.control.dual_lr > 0"
            )
        if not self.lam_min <= max(self.lam, 1e-3):
            raise ConfigError(
                f"model.control.lam_min must be in (0, model.control.lam], got {self.lam_min}"
            )


@dataclass
class SearchConfig(_Checked):
    """``loss.encoder=search`` (ours, coder/bound.py): greedy flips of the code's bound."""

    _prefix = "model.search."
    flips: int = setting(1, 1)  # greedy flips per codebook and iteration
    weight: float = setting(1.0, 0.0)  # weight of the flip term (times the drop of the bound
    # it promises)
    messages: int | None = setting(None, 1)  # bound, search: score the code on this many of
    # the batch's messages (null: all; the cost grows with messages 4^mu steps |S|^2)
    rounds: int | None = setting(None, 1)  # bound, search: score this many of each message's
    # rounds, a window moved on by as many every iteration so that every round is scored in
    # turn (null: all; the cost grows with the rounds: 32 at k = 128, mu = 4)
    anchor: float = setting(0.0, 0.0)  # weight of a cross-entropy holding every entry at the
    # flipped code (keeps a warm-started code while its flipped entries move)


@dataclass
class InitConfig(_Checked):
    """The encoder's warm start (ours, coder/warm_start.py; the paper starts at random)."""

    _prefix = "model.init."
    code: str | None = setting(None, choices=("simplex", "random_code"))  # null (the paper:
    # random weights) | simplex: first fit the encoder to the linear code of the cycled
    # nonzero mu-bit columns in every state (binary actions only) | random_code: to a round
    # code drawn from the target policy
    steps: int = setting(300, 1)  # the fit's Adam steps
    draws: int = setting(16, 1)  # random_code: codes drawn; the lowest union bound is fitted
    search: int = setting(0, 0)  # random_code: > 0 fits one round code for every round,
    # improved first by up to this many greedy flips of its exact bound and long-run reward
    restarts: int = setting(1, 1)  # search: independent searches, each from its best of
    # draws; the lowest bound that meets the level is fitted
    by_start: bool = False  # search: then search that code further as one round code per
    # start state s_tau, which the encoder sees in its feedback (needs net.start_feedback)
    chain: bool = False  # search: then search a tail-biting chained code from it, round tau's
    # rules keyed by block tau - 1 too, the first round's by the last block (coder/chained.py;
    # needs net.previous_block, not with by_start)
    decoder: bool = False  # chain: the chain decoder's scores start at the searched code's
    # log-likelihoods (exact MAP for an encoder that plays the code), then train
    lr: float | None = setting(None, above=0.0)  # the fit's learning rate (null: lr_encoder)
    aim: float | None = setting(None, 0.0)  # search: the reward above code.min_reward it aims
    # at (null: min(0.01, (V* - V) / 4), coder/target.py's aimed_level; 0: V itself)


@dataclass
class TailConfig(_Checked):
    """The decoder-only phase at the end of a run (ours)."""

    _prefix = "model.tail."
    encoder_iterations: int | None = setting(None, 0)  # set: critic and encoder train only
    # this many iterations, then the decoder alone (null: no tail)
    optimizer: str = setting("resumed", choices=("resumed", "fresh"))  # the tail goes on with
    # the decoder's optimizer state | fresh: Adam's moments and Lookahead's slow weights anew
    start: str = setting("last", choices=("last", "best_met"))  # the tail polishes the code
    # as it stands | best_met: where the last validation missed the reward level, the encoder
    # and decoder of the best validation that met it


@dataclass
class OptimConfig(_Checked):
    """Adam inside Lookahead for each network, and the steps per iteration."""

    _prefix = "model.optim."
    lr_encoder: float = setting(1.0e-3, above=0.0)
    lr_decoder: float = setting(1.0e-3, above=0.0)
    lr_critic: float = setting(1.0e-3, above=0.0)
    schedule: str = setting("constant", choices=("constant", "cosine"))  # constant (the
    # paper) | cosine: decay over `iterations` to min_ratio
    min_ratio: float = setting(0.05, 0.0, 1.0)
    lookahead_k: int = setting(5, 1)
    lookahead_alpha: float = setting(0.5, 0.0, 1.0, above=0.0)
    decoder_steps: int = setting(2, 1)  # decoder steps per iteration (the paper: 2)


@dataclass
class ModelConfig(_Checked):
    """The coder: networks, losses, lambda, the search, the warm start, the tail, optimizers."""

    net: NetConfig = field(default_factory=NetConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    init: InitConfig = field(default_factory=InitConfig)
    tail: TailConfig = field(default_factory=TailConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def check(self) -> None:
        if self.init.by_start and not (self.init.search and self.net.start_feedback):
            raise ConfigError(
                "model.init.by_start=true needs model.init.search > 0 and "
                "model.net.start_feedback=true (the encoder must see every round's start state)"
            )
        if self.init.chain and (self.init.by_start or not self.init.search):
            raise ConfigError(
                "model.init.chain=true needs model.init.search > 0 and model.init.by_start=false"
            )
        if self.init.decoder and not (self.init.chain and self.net.decoder_input == "chain_pairs"):
            raise ConfigError(
                "model.init.decoder=true needs model.init.chain=true and "
                "model.net.decoder_input=chain_pairs (it sets the chain decoder's scores)"
            )
        if self.init.chain != self.net.previous_block:
            raise ConfigError(
                "model.init.chain=true and model.net.previous_block=true go together (the "
                "encoder must see the last block at round 1 to play a tail-biting chained code)"
            )
        if self.net.previous_block and self.tail.encoder_iterations != 0:
            raise ConfigError(
                "model.net.previous_block=true needs model.tail.encoder_iterations=0 (its "
                "encoder is fitted to the chained code and kept: no encoder step varies a block "
                "of it)"
            )


@dataclass
class DataConfig(_Checked):
    _prefix = "data."
    batch_size: int = setting(1024, 1)  # B messages per iteration
    mode: str = setting("continuous", choices=MODES)  # continuous: each slot's next message
    # starts where its last ended | reset: every message starts in s_0
    val_messages: int = setting(4096, 1)  # the fixed validation set
    val_batch_size: int = setting(1024, 1)


@dataclass
class TrainerConfig(_Checked):
    """Lightning Trainer arguments (``threads`` is ours: torch's threads, null: the cores)."""

    _prefix = "trainer."
    accelerator: str = "cpu"
    devices: Any = 1  # a count, or auto
    num_nodes: int = setting(1, 1)
    strategy: str = "auto"  # ddp_find_unused_parameters_true for trainer=ddp
    precision: str = "32-true"
    enable_progress_bar: bool = True
    log_every_n_steps: int = setting(1, 1)
    threads: int | None = setting(None, 1)

    def check(self) -> None:
        devices = self.devices
        if isinstance(devices, int | float) and not isinstance(devices, bool) and devices < 1:
            raise ConfigError(f"trainer.devices must be >= 1 (or auto), got {devices}")
        if self.accelerator in GPU_ACCELERATORS:
            check_device("cuda", "trainer.accelerator=" + self.accelerator)


@dataclass
class CheckpointConfig:
    monitor: str = "val/select"  # best.ckpt: the lowest BER that meets the reward level
    mode: str = "min"
    save_last: bool = True


@dataclass
class CallbacksConfig(_Checked):
    _prefix = "callbacks."
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    stop_below: float | None = setting(None, 0.0)  # end at the first validation whose
    # val/select is below this (e.g. 1e-9: no bit error at a met reward level); null: never


@dataclass
class LoggerConfig:
    name: str = "tb"  # TensorBoard's folder in the run folder


GPU_ACCELERATORS = ("gpu", "cuda")  # trainer.accelerator values that put the networks on a GPU


def check_device(device: str, key: str) -> None:
    """A torch device this process can use: cpu, or cuda[:i] with that GPU visible."""
    import torch  # here, so that the config (and the capacity tools) load without torch

    try:
        where = torch.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"{key} must be cpu or cuda[:i], got {device!r}") from None
    if where.type not in ("cpu", "cuda"):
        raise ConfigError(f"{key} must be cpu or cuda[:i], got {device!r}")
    if where.type == "cuda" and (where.index or 0) >= torch.cuda.device_count():
        raise ConfigError(
            f"{key} needs a CUDA GPU{'' if where.index is None else f' {where.index}'}, and "
            f"torch sees {torch.cuda.device_count()} (torch {torch.__version__}, CUDA "
            f"{torch.version.cuda or 'not built in'})"
        )


def _check_env(env: dict) -> None:
    """The environment's common settings (each environment checks the rest when built)."""
    for key, low, high in (("p", 0.0, 1.0), ("reward", None, None)):
        value = env.get(key)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"env.{key} must be a finite number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"env.{key} must be a finite number, got {value!r}")
        if low is not None and not low <= value <= high:
            raise ConfigError(f"env.{key} must be in [{low}, {high}], got {value!r}")
    if "path" in env and not isinstance(env["path"], str):
        raise ConfigError(f"env.path must be a string, got {env['path']!r}")


@dataclass
class TrainConfig(_Checked):
    """``python train.py``: conf/train.yaml picks the groups (env, experiment)."""

    seed: int = setting(0, 0)
    iterations: int = setting(1000, 1)  # the budget in Act2Comm iterations (s_in + 3 optimizer
    # steps each)
    val_every: int = setting(100, 1)  # iterations between validations (and checkpoints)
    ckpt_path: str | None = None  # resume: ckpt_path=RUN/checkpoints/last.ckpt [iterations=N]
    checkpoint_minutes: float | None = setting(10.0, above=0.0)  # also save last.ckpt every
    # this many minutes of wall time (null: never)
    env: dict[str, Any] = field(default_factory=dict)  # conf/env/*.yaml (open: any user MDP)
    code: CodeConfig = field(default_factory=CodeConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    callbacks: CallbacksConfig = field(default_factory=CallbacksConfig)

    def check(self) -> None:
        _check_env(self.env)
        rounds, memory = self.code.k // self.code.mu, self.model.net.chain_memory
        if self.model.init.chain and rounds < memory + 1:
            raise ConfigError(
                f"model.init.chain=true needs more rounds than model.net.chain_memory = "
                f"{memory} (code.k / code.mu >= {memory + 1})"
            )


@dataclass
class EvaluateConfig(_Checked):
    """``python evaluate.py``: a checkpoint (scheme=act2comm) or a baseline scheme."""

    scheme: str = setting("act2comm", choices=SCHEMES)  # act2comm needs ckpt_path
    ckpt_path: str | None = None
    n_messages: int = setting(100000, 1)
    batch_size: int = setting(4096, 1)  # at most this many independent slots, each sending
    # back to back
    mode: str = setting("continuous", choices=MODES)  # reset: every message from s_0
    burn_in: int | None = setting(None, 0)  # messages per slot sent before counting (null:
    # the target policy's mixing time from the initial state, at least 1; 0 in reset mode)
    target_errors: int | None = setting(None, 1)  # set: send until this many errors
    # (target_unit) or max_messages
    target_unit: str = setting("bit", choices=("bit", "block"))  # what target_errors counts
    max_messages: int | None = setting(None, 1)  # the limit with target_errors (null:
    # n_messages)
    progress: bool | None = None  # a progress bar (null: when stderr is a terminal)
    threads: int | None = setting(None, 1)  # torch threads (null: the cores this process
    # may use)
    decoder: str | None = None  # neural | ml | ml_bitwise (exact, k <= 16) | beam |
    # beam_bitwise (act2comm, any k); null: neural for act2comm, ml for the baselines
    beam_width: int = setting(BEAM_WIDTH, 1)  # beam: prefixes kept per message and round (cost:
    # rounds x beam_width x 2^mu encoder rows per message)
    seed: int = setting(0, 0)
    order: str = "posterior"  # posterior_matching: lay messages out by posterior (ties by
    # index) | index
    form: str = "table"  # posterior_matching: all 2^k posteriors (k <= 20) | intervals
    # (the posterior as classes of message indices: any k)
    output: str | None = None  # the JSON report (null: evaluation.json in the run folder)
    device: str = "cpu"  # where a checkpoint's networks run (cuda, cuda:1); the channel and
    # the baselines stay on the CPU
    env: dict[str, Any] = field(default_factory=dict)
    code: CodeConfig = field(default_factory=CodeConfig)

    def check(self) -> None:
        _check_env(self.env)
        check_device(self.device, "device")


def _register() -> None:
    """The schemas and their groups' defaults in Hydra's ConfigStore (the yaml files of
    conf/ compose them)."""
    store = ConfigStore.instance()
    store.store(name="train_schema", node=TrainConfig)
    store.store(name="evaluate_schema", node=EvaluateConfig)
    for group, name, node in (
        ("code", "default", CodeConfig),
        ("model", "act2comm", ModelConfig),
        ("data", "default", DataConfig),
        ("trainer", "cpu", TrainerConfig),
        ("logger", "tensorboard", LoggerConfig),
        ("callbacks", "default", CallbacksConfig),
    ):
        store.store(group=group, name=name, node=node)


_register()

_KINDS = {int: "an integer", float: "a finite number", bool: "true or false", str: "a string"}


def _field_type(schema, dotted: str):
    """The declared type of ``dotted`` in the dataclass ``schema`` (None where open)."""
    node = schema
    for part in dotted.split("."):
        hints = get_type_hints(node) if is_dataclass(node) else {}
        if part not in hints:
            return None
        node = hints[part]
    return node


def explain(error: OmegaConfBaseException, schema=TrainConfig) -> str:
    """An OmegaConf error (a value of the wrong type, an unknown key) in one line."""
    key = error.full_key or error.key or "?"
    if isinstance(error, ConfigKeyError):
        return f"{key} is not a setting (see act2comm/config.py for the settings)"
    if isinstance(error, ValidationError):
        kind = _field_type(schema, key)
        kind = next((words for t, words in _KINDS.items() if kind in (t, t | None)), None)
        if kind is not None:
            return f"{key} must be {kind}, got {error.value!r}"
    message = error.msg.splitlines()[0]
    if "not in struct" in message:  # e.g. env.kwargs.map_name: an open dict's new key
        message += f"; a key the config does not hold yet is added as +{key}=VALUE"
    return f"{key}: {message}"


def composition_error(error: Exception, schema) -> str:
    """What Hydra refused, in one line: the setting and the value for a typed one, else the
    first lines of Hydra's and OmegaConf's messages."""
    if isinstance(error, MissingConfigException) and error.options:
        return unknown_option(error.missing_cfg_file or "", list(error.options))
    cause = error if isinstance(error, OmegaConfBaseException) else error.__cause__
    if isinstance(cause, OmegaConfBaseException) and schema is not None:
        return explain(cause, schema)
    lines = [str(error).strip().splitlines()[0]]
    if cause is not None and str(cause).strip():
        lines.append(str(cause).strip().splitlines()[0])
    return " ".join(lines)


def unknown_option(missing: str, options: list[str]) -> str:
    """An unknown option of a config group (``env=lucky_weel``: Hydra's missing file
    ``env/lucky_weel``), with the closest choice and every choice."""
    group, _, name = missing.rpartition("/")
    close = difflib.get_close_matches(name, options, n=1)
    hint = f" (did you mean {group}={close[0]}?)" if close else ""
    return f"{group}={name} is not a choice{hint}; the choices of {group}: {', '.join(options)}"


def validate(config: dict, schema=TrainConfig):
    """``config`` (plain containers) checked against ``schema``: the frozen typed config (an
    instance of ``schema``, every default filled in); ``ConfigError`` naming the first bad
    key."""
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), config))
    except OmegaConfBaseException as e:
        raise ConfigError(explain(e, schema)) from None


def as_dict(config) -> dict:
    """A typed config as plain containers (what a checkpoint stores)."""
    return OmegaConf.to_container(OmegaConf.structured(config), resolve=True)


# --- resuming, and older checkpoints -----------------------------------------------------

CONFIG_VERSION = 2  # stored beside every checkpoint's config (``hyper_parameters``)

# Version 1 kept model.* flat; version 2 groups it. Every setting was added with the
# behaviour of the runs before it as its default, so one a stored config lacks takes it.
FLAT_MODEL_KEYS = {  # version 1's model.KEY: today's model.GROUP.NAME
    "d": "net.d",
    "decoder_d": "net.decoder_d",
    "encoder_layers": "net.encoder_layers",
    "decoder_layers": "net.decoder_layers",
    "heads": "net.heads",
    "critic_hidden": "net.critic_hidden",
    "fast_path": "net.fast_path",
    "feedback": "net.feedback",
    "start_feedback": "net.start_feedback",
    "previous_block": "net.previous_block",
    "chain_memory": "net.chain_memory",
    "encoder_attention": "net.encoder_attention",
    "decoder_input": "net.decoder_input",
    "state_repr": "net.state_repr",
    "encoder_loss": "loss.encoder",
    "gamma": "loss.gamma",
    "bound_gamma": "loss.bound_gamma",
    "s_in": "loss.s_in",
    "sigma_w2": "loss.sigma_w2",
    "lam": "control.lam",
    "control_on": "control.of",
    "lam_update": "control.update",
    "dual_lr": "control.dual_lr",
    "lam_min": "control.lam_min",
    "lam_warmup": "control.warmup",
    "search_flips": "search.flips",
    "search_weight": "search.weight",
    "search_messages": "search.messages",
    "search_rounds": "search.rounds",
    "search_anchor": "search.anchor",
    "encoder_init": "init.code",
    "init_steps": "init.steps",
    "init_draws": "init.draws",
    "init_search": "init.search",
    "init_restarts": "init.restarts",
    "init_by_start": "init.by_start",
    "init_chain": "init.chain",
    "init_decoder": "init.decoder",
    "init_lr": "init.lr",
    "init_aim": "init.aim",
    "encoder_iterations": "tail.encoder_iterations",
    "tail_optimizer": "tail.optimizer",
    "tail_from": "tail.start",
    "lr_encoder": "optim.lr_encoder",
    "lr_decoder": "optim.lr_decoder",
    "lr_critic": "optim.lr_critic",
    "lr_schedule": "optim.schedule",
    "lr_min_ratio": "optim.min_ratio",
    "lookahead_k": "optim.lookahead_k",
    "lookahead_alpha": "optim.lookahead_alpha",
    "decoder_steps": "optim.decoder_steps",
}

# settings of the earliest version-1 reports that the code no longer has, at the one value
# those reports hold: dropped at that value, refused ("not a setting") at any other
RETIRED_FLAT_KEYS = {"message_input": "bits", "sigma_w2_final": None, "z_rms": 0.0}


def upgrade(config: dict, version: int | None = None):
    """A stored run config of ``version`` (a checkpoint's, of any age) as today's typed
    config: version 1's flat ``model.*`` keys moved to their groups
    (:data:`FLAT_MODEL_KEYS`), then checked (:func:`validate`). Without a version (an
    evaluation report's copy of a run's config), a ``model`` holding a flat key is version 1."""
    if version is None:
        version = 1 if set(config.get("model", {})) & set(FLAT_MODEL_KEYS) else CONFIG_VERSION
    if version < 2:
        model: dict = {}
        for key, value in config.get("model", {}).items():
            if key in RETIRED_FLAT_KEYS and value == RETIRED_FLAT_KEYS[key]:
                continue
            set_key(model, FLAT_MODEL_KEYS.get(key, key), value)
        config = {**config, "model": model}
    return validate(config)


# The settings a resumed run may change; everything else is the checkpoint's own
RESUMABLE = (
    "iterations",
    "ckpt_path",
    "checkpoint_minutes",
    "trainer.threads",
    "trainer.enable_progress_bar",
)


TAIL_KEYS = ("model.tail.encoder_iterations", "model.tail.optimizer", "model.tail.start")


def _same_past(key: str, have: dict, asked: dict, done: int) -> bool:
    """The decoder-only tail's settings (``TAIL_KEYS``) may change on resume where the
    iterations run so far are those of both settings: neither ``model.tail.encoder_iterations``
    (null: none) lies before the checkpoint's iteration, so a finished run gains a tail as
    the longer run would have."""
    limits = (have.get(TAIL_KEYS[0]), asked.get(TAIL_KEYS[0]))
    return key in TAIL_KEYS and all(v is None or int(v) >= done for v in limits)


def resumed_config(stored: dict, composed: dict, default: dict, done: int = 0) -> dict:
    """The stored config with the resumable settings of the command line.

    ``composed`` is the command line's config and ``default`` the config with no overrides:
    a setting the command line changed (they differ there) must either be resumable (at the
    checkpoint's iteration ``done``) or agree with the stored value, else the resume is
    refused rather than silently training another run."""
    have, asked, base = flatten(stored), flatten(composed), flatten(default)
    changed = sorted(k for k in asked.keys() | base.keys() if not same(asked.get(k), base.get(k)))
    config = copy.deepcopy(stored)
    for key in changed:
        if key in RESUMABLE or _same_past(key, have, asked, done):
            set_key(config, key, asked.get(key))
        elif not same(asked.get(key), have.get(key)):
            raise ConfigError(
                f"{key}={asked.get(key)} contradicts the checkpoint's {key}={have.get(key)}; "
                f"a resumed run keeps its own config, only {', '.join(RESUMABLE)} may change"
            )
    for key in RESUMABLE:  # settings older checkpoints lack take today's defaults
        if key not in have and key not in changed:
            set_key(config, key, asked.get(key))
    config["ckpt_path"] = composed["ckpt_path"]
    return config


def run_settings(
    composed: dict,
    stored: TrainConfig | None = None,
    default: dict | None = None,
    done: int = 0,
) -> TrainConfig:
    """The typed config a run trains with: ``composed`` (the command line's) checked, for a
    fresh run; for a resumed one the checkpoint's ``stored`` config with the command line's
    resumable settings (:func:`resumed_config`, ``default`` the config with no overrides),
    checked, whose ``iterations`` may not lie below the ``done`` ones."""
    if stored is None:
        return validate(composed)
    stored = as_dict(stored)
    config = validate(resumed_config(stored, composed, default or composed, done))
    if done > config.iterations:
        raise ConfigError(
            f"the checkpoint is at iteration {done}: iterations must be >= {done}, "
            f"got {config.iterations}"
        )
    return config


def less_named(default: dict, overrides: list[str]) -> dict:
    """``default`` (the config with no overrides) less the settings ``overrides`` (Hydra's
    ``key=value`` strings) name, so that a resume counts a named setting as changed even
    where it asks for the default value (``iterations=1000``, the default, on a checkpoint
    of 600 iterations)."""
    out = copy.deepcopy(default)
    for override in overrides:
        *parents, leaf = override.split("=", 1)[0].lstrip("+~").split(".")
        node = out
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    return out


def flatten(config: dict, prefix: str = "") -> dict:
    """Nested dicts as one level of dotted keys (``{"model": {"net": {"d": 32}}}`` ->
    ``model.net.d``)."""
    flat = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def set_key(config: dict, dotted: str, value) -> None:
    """``config[a][b] = value`` for ``dotted = "a.b"``."""
    *groups, last = dotted.split(".")
    for group in groups:
        config = config.setdefault(group, {})
    config[last] = value


def same(a, b) -> bool:
    """Config values equal as written or as numbers (``1/3`` and ``0.3333333333333333``)."""
    if a == b and type(a) is type(b):
        return True
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return False
    if str(a) == str(b):
        return True
    try:
        return abs(Fraction(str(a)) - Fraction(str(b))) < Fraction(1, 10**9)
    except (ValueError, ZeroDivisionError):
        return False
