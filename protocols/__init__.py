"""snapbench.protocols."""
