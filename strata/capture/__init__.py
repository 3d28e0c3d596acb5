"""Capture: from photographs to cameras, silhouettes and the macro-scale shape (thesis ch. 3)."""
