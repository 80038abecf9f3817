"""Free Lie algebra layer (placeholder, filled below)."""
