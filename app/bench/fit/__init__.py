"""bench fit."""
