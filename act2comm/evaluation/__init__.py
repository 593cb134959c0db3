"""Evaluation with honest statistics: intervals, message counts, provenance."""
