# Checkpoint evaluation: python evaluate.py ckpt_path=PATH [overrides]
ckpt_path: ???
n_messages: 100000
batch_size: 4096       # independent slots, each sending its messages back to back
mode: continuous       # continuous | reset
decoder: neural        # exact MAP decoders arrive with the rest of the evaluation issue
seed: 0
output: ${hydra:runtime.output_dir}/evaluation.json

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
