"""Render: the CPU reference rasterizer (z-buffer, exact coverage) and quick shaded previews of meshes."""
