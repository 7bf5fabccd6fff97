"""Training of the embedded default model (weights_tools/train_default.py runs it all)."""
