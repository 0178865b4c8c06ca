"""Neural-network parts of GPNet (pure PyTorch, CPU or CUDA)."""
