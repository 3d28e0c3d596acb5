"""Apps: the interactive windows — ``strata view`` (viewer/) and ``strata edit-tracks`` (track_editor/) — on one
GLFW window helper (window.py). They drive the renderers; no layer below imports them."""
