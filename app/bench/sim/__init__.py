"""bench sim."""
