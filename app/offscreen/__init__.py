"""offscreen."""
