checkpoint:
  monitor: val/select  # validation BER among validations that meet code.min_reward (within 0.02)
  mode: min
  save_last: true
