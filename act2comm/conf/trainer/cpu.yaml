accelerator: cpu
devices: 1
enable_progress_bar: true
log_every_n_steps: 1    # in iterations (batches), not optimizer steps
threads: null          # torch threads per process (null: the usable cores / the jobs of a sweep)
