batch_size: 1024       # messages per iteration (the paper: 4096)
mode: continuous       # continuous (messages back to back) | reset (each from the initial state)
val_messages: 4096     # a fixed message set, sent back to back
val_batch_size: 1024
