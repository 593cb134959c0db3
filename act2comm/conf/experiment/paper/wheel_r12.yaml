# @package _global_
# The paper's literal settings (batch 4096, 20000 iterations: days on 2 CPU cores, a GPU
# job; the zoo's rows shrink the budget). The fast recipe: +experiment=wheel_r12.
# Lucky Wheel, pure communication, k = 12, mu = 3, R = 1/2 (the paper's setting otherwise).
defaults:
  - override /env: lucky_wheel
code:
  rate: 1/2
model:
  control:
    lam: 0.0
data:
  batch_size: 4096
iterations: 20000
