accelerator: cpu
devices: 1
enable_progress_bar: true
log_every_n_steps: 23   # optimizer steps (s_in + 3 per iteration): about once per iteration
