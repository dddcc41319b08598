"""Data in and out: atomic writes, MCAP bags, TUM sequences, map exports, provenance."""
