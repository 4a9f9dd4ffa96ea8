"""BTF fitting (thesis chapter 4): normal, ambient and specular maps from photometric stacks."""
