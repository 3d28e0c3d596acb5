"""Model: from captured geometry and photos to the multi-resolution model (thesis ch. 4–6) — decimation,
atlas, warping photos into texture space, dynamic textures and their direction tables (view or light),
fixed-camera relightable and view-dependent models, the SfM model, and displacement maps baked from scans."""
