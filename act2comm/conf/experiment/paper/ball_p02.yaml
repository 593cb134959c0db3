# @package _global_
# The paper's literal settings (batch 4096, 20000 iterations: days on 2 CPU cores, a GPU
# job; the zoo's rows shrink the budget). The fast recipe: +experiment=ball_p02.
# Catch the Ball, p = 0.2, R = 1/4, the capacity-reward policy at V = 0.8 as the target.
defaults:
  - override /env: catch_ball
env:
  p: 0.2
code:
  rate: 1/4
  target: capacity
  min_reward: 0.8
model:
  control:
    lam: 20.0
data:
  batch_size: 4096
iterations: 20000
