# The networks on one CUDA GPU (python train.py trainer=gpu): the TrainerConfig defaults, and
# the encoder, decoder and critic on the GPU. The EAS channel, the messages, the slots and
# their generators stay on the CPU (act2comm/channel.py, act2comm/training/data.py).
accelerator: gpu
devices: 1
