"""bench render."""
