"""Eval: figures of merit for Strata's results (silhouette reprojection IoU for the visual hull)."""
