"""The Act2Comm coder (Sec. 5): encoder, quantizer, decoder, critic and the control loss."""
