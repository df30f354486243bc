"""Core types shared by every stage: errors, configuration loading, geometry, per-frame records and file formats."""
