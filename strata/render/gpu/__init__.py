"""GPU renderer (moderngl, OpenGL 4.3 core) for scenes of ordinary and dynamic-textured objects (thesis §4.5).

Three techniques draw the dynamic textures — ``blend`` (multi-pass fixed-function blending, §4.5.1),
``packed`` (multi-pass programmable on the stored 8-bit planes, §4.5.2) and ``single`` (one pass with the
coefficient table in the shader, §4.5.3); ordinary objects use the Phong program (§2.1.3) in all of them.
Everything is checked against :func:`strata.render.software.render`; see docs/gpu.md.
"""

from strata.render.gpu.context import UnsupportedTechnique, create_context
from strata.render.gpu.renderer import TECHNIQUES, GpuRenderer, clip_matrix

__all__ = ["TECHNIQUES", "GpuRenderer", "UnsupportedTechnique", "clip_matrix", "create_context"]
