"""Model: from captured geometry and photos to the multi-resolution model (thesis ch. 4–6)."""
