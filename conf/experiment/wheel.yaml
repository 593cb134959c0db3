# @package _global_
# Lucky Wheel, pure communication (lambda = 0), k = 12, mu = 3, R = 1/3: the `make train` job,
# sized to finish in a few minutes on 2 CPU cores.
defaults:
  - override /env: lucky_wheel
code:
  rate: 1/3
model:
  lam: 0.0
iterations: 600
val_every: 100
