"""snapbench.mocks."""
