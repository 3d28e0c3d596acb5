"""Exchange: the files Strata writes and reads, each format's reader and writer together — the glTF binary
container, its STRATA_dynamic_texture and STRATA_displacement extensions behind the model-file entry points,
mesh files through trimesh, and JSON scenes of models and meshes."""
