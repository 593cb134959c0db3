"""Figures: the capacity curves and trade-off panels (:mod:`.plots`), one message drawn
step by step (:mod:`.trace`)."""
