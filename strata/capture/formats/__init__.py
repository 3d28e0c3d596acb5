"""Capture layouts on disk: the native folder and the importers (Middlebury, NeRF, COLMAP)."""
