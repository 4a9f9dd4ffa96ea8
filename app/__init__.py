"""clothlab application layer: CLI, GGUI window, offscreen runner, figures, benchmarks."""
