"""Run by tests/test_training.py: a few Act2Comm iterations on 2 CPU processes (gloo DDP).

Rank 0 writes JSON with every rank's parameter checksum after training, a checksum of the
messages each rank drew, and the validation BER of each rank's own messages next to the
torchmetrics BER (which syncs over ranks).
Usage: python tests/helpers/ddp_check.py OUT.json [overrides]
"""

import json
import sys
from pathlib import Path

import lightning as L
import torch
import torch.distributed as dist

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from act2comm.coder.system import labels_to_bits, message_blocks  # noqa: E402
from act2comm.config import as_dict  # noqa: E402
from act2comm.training.metrics import BitErrorRate  # noqa: E402
from act2comm.training.module import optimizer_steps  # noqa: E402
from act2comm.training.run import build, compose_config, end_process_group  # noqa: E402


def main(out: str, *overrides: str) -> None:
    config = compose_config("env=lucky_wheel", "trainer=ddp", *overrides)
    module, data = build(config)
    trainer_args = {k: v for k, v in as_dict(config.trainer).items() if k != "threads"}
    trainer = L.Trainer(
        **trainer_args,
        max_steps=optimizer_steps(config.model, config.iterations),
        logger=False,
        enable_checkpointing=False,
        enable_model_summary=False,
        limit_val_batches=0,
    )
    trainer.fit(module, data)
    params = torch.cat([p.detach().flatten() for p in module.parameters()]).double()
    bits = data.sample_messages()  # each rank's own next messages
    with torch.no_grad():
        sent = data.send(module.encoder, message_blocks(bits, module.spec))
        decoded = labels_to_bits(module.decoder(sent.states).argmax(-1), module.spec)
    ber = BitErrorRate()  # syncs its counts over the ranks on compute()
    ber.update(decoded, bits)
    local = torch.tensor([(decoded != bits).sum().item(), bits.numel()], dtype=torch.float64)
    rows = [torch.zeros(4, dtype=torch.float64) for _ in range(dist.get_world_size())]
    mine = torch.cat(
        [params.sum()[None], (params**2).sum()[None], bits.double().sum()[None], local[:1]]
    )
    dist.all_gather(rows, mine)
    totals = [torch.zeros(2, dtype=torch.float64) for _ in range(dist.get_world_size())]
    dist.all_gather(totals, local)
    synced = float(ber.compute())
    if trainer.global_rank == 0:
        pooled = sum(t[0] for t in totals) / sum(t[1] for t in totals)
        Path(out).write_text(
            json.dumps(
                {
                    "ranks": [r.tolist() for r in rows],
                    "torchmetrics_ber": synced,
                    "pooled_ber": float(pooled),
                    "rank_bers": [float(t[0] / t[1]) for t in totals],
                }
            )
        )
    end_process_group()  # as train does at exit


if __name__ == "__main__":
    main(*sys.argv[1:])
