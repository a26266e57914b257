"""Small bundled sample motions."""
