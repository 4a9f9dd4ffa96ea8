"""Cloth simulation (thesis chapter 3): particles, Verlet, Jakobsen constraints, colliders."""
