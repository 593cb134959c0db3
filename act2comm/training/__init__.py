"""Training Act2Comm with Lightning: the module, the data, the optimizer, the metrics."""
