# SLURM via submitit (pip install act2comm[slurm]; no cluster is reachable from our machines,
# so this is configuration only): python train.py -m hydra/launcher=slurm \
#     hydra.launcher.partition=gpu +experiment=wheel model.control.lam=0,2,10 code.rate=1/3,1/5
defaults:
  - submitit_slurm
timeout_min: 720
cpus_per_task: 8
gpus_per_node: 0      # 1 with trainer.accelerator=gpu
tasks_per_node: 1     # = trainer.devices for trainer=ddp on one node
nodes: 1              # = trainer.num_nodes
mem_gb: 16
partition: null
