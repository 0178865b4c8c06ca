"""Training GPNet on a dataset, with validation by the evaluation harness (above eval and
planning in the layers, so that model stays below both)."""
