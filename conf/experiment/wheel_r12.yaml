# @package _global_
# Lucky Wheel, pure communication, k = 12, mu = 3, R = 1/2 (the paper's setting otherwise).
defaults:
  - override /env: lucky_wheel
code:
  rate: 1/2
model:
  lam: 0.0
data:
  batch_size: 4096
iterations: 20000
