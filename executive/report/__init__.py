"""The inspector's report: the HTML page, its map, per-face inspection and mosaics."""
