"""Strata: photographs of a real object -> a multi-resolution graphics model, rendered in real time.

Data flows one way through the subpackages (lower layers never import higher ones)::

    capture  (cameras, calibration, silhouettes, visual hull)
      -> model   (simplification; later atlas, dynamic texture, displacement)
      -> render  (CPU reference rasterizer; later GPU techniques)
      -> export  (mesh files; later glTF)

``strata.eval`` measures results and ``strata.cli`` drives everything; both sit on top.
"""

__version__ = "0.1.0"
