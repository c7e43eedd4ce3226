"""snapbench.design."""
