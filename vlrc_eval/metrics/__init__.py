"""Metrics: numpy-only functions and mergeable sums. No file access here."""
