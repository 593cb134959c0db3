# @package _global_
# The Lucky Wheel at lambda = 0, R = 1/5, with make train's budget (experiment/wheel.yaml);
# the paper's literal settings: +experiment=paper/wheel_r15.
defaults:
  - wheel
code:
  rate: 1/5
