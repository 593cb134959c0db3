# @package _global_
# The paper's literal settings (batch 4096, 20000 iterations: days on 2 CPU cores, a GPU
# job; the zoo's rows shrink the budget). The fast recipe: +experiment=robot_p02.
# Erratic Robot, p = 0.2, R = 1/5, the capacity-reward policy at V = 0.45 as the target.
defaults:
  - override /env: erratic_robot
code:
  rate: 1/5
  target: capacity
  min_reward: 0.45
model:
  control:
    lam: 20.0
data:
  batch_size: 4096
iterations: 20000
