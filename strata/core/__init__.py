"""Core: the ground floor every layer stands on — cameras, image and mask I/O, the JSON reader and typed fields,
the triangle mesh, the CPU rasterizer (visibility from a camera), errors and safe outputs, colour, profiling."""
