checkpoint:
  monitor: val/ber
  mode: min
  save_last: true
