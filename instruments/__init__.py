"""snapbench.instruments."""
