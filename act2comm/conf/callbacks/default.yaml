checkpoint:
  monitor: val/select  # validation BER among validations that meet code.min_reward (within 0.02)
  mode: min
  save_last: true
stop_below: null       # end at the first validation with val/select below this (null: never)
