"""snapbench.analysis."""
