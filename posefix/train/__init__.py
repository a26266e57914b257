"""Training: windows from the train split and the training loops."""
