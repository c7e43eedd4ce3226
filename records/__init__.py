"""The suite's data layer: run files (records/runfile.py) and their catalog, written by the
protocols and read by analysis, design and the viewer (docs/architecture.md)."""
