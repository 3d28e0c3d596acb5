"""Apps: what users run on top of the renderers and the capture system — the interactive windows (``strata view``
in viewer/, ``strata edit-tracks`` in track_editor/, on one GLFW window helper, window.py), the web viewer (web/),
the Blender add-on (blender/) and batch capture on Dask (batch.py). No layer below imports them."""
