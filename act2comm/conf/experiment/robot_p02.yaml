# @package _global_
# The trade-off recipe (experiment/tradeoff.yaml) at erratic_robot, p = 0.2, R = 1/5, V = 0.45; the
# paper's literal settings: +experiment=paper/robot_p02.
defaults:
  - tradeoff
  - override /env: erratic_robot
env:
  p: 0.2
code:
  rate: 1/5
  min_reward: 0.45
