# @package _global_
# Lucky Wheel, pure communication (lambda = 0), k = 12, mu = 3, R = 1/3: the `make train` job,
# sized to finish in a few minutes on 2 CPU cores.
defaults:
  - override /env: lucky_wheel
code:
  rate: 1/3
model:
  control:
    lam: 0.0
  optim:
    lr_encoder: 3.0e-3   # 3x the paper's 1e-3 for this short budget (not tuned yet)
    lr_decoder: 3.0e-3
    lr_critic: 3.0e-3
data:
  batch_size: 256
iterations: 300
val_every: 50
