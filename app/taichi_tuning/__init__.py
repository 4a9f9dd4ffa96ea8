"""taichi_tuning."""
