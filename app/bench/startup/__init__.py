"""bench startup."""
