"""Synthetic data with known truth, for the demo, the tests and the benchmarks: a turntable capture of a
procedural object, a light stage over a relief, a planar relief seen from many views, point tracks, a glossy
sphere with exact view-dependent appearance. Production layers never import it."""
