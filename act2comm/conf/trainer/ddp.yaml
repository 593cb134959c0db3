# DDP on the CPU cores (python train.py trainer=ddp): the TrainerConfig defaults, and
devices: 2
strategy: ddp_find_unused_parameters_true
