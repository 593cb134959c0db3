# Lightning's DDP: trainer=ddp [trainer.devices=N trainer.num_nodes=M]. On CPU the processes
# talk over gloo; on GPUs set trainer.accelerator=gpu (NCCL). Each process draws its own
# messages and channel noise (the seed is offset by the rank); gradients are averaged.
accelerator: cpu
devices: 2
num_nodes: 1
strategy: ddp_find_unused_parameters_true  # each optimizer step trains one network
enable_progress_bar: true
log_every_n_steps: 1
threads: null          # torch threads per process (null: the usable cores / the jobs of a sweep)
