"""Campaigns: missions over worlds and seeds, scores against the truth, tables."""
