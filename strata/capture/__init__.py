"""Capture: from photographs to cameras, silhouettes and the macro-scale shape (thesis ch. 3) — calibration,
the capture folder formats, segmentation, the visual hull (marching intersections, voxel carving), KLT
tracking and orthographic factorization. The hull comes back as a :class:`~strata.core.mesh.TriangleMesh`."""
