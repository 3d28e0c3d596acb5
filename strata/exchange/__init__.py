"""Export: model files that other tools open."""
