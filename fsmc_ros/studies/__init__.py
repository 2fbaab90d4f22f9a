"""Offline studies over many runs: Monte-Carlo robustness and law comparisons."""
