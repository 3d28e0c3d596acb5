"""The GPU (moderngl, OpenGL 4.3 core) renderers, shaders beside their modules (thesis §4.5, §5.2).

Every GPU class stands on :mod:`.base` (one context, resource cache, programs, targets). Surfaces:
:class:`GpuRenderer` draws ordinary objects with the Phong program (§2.1.3, :mod:`.material`) and dynamic
textures with ``blend`` (multi-pass fixed-function blending, §4.5.1), ``packed`` (multi-pass programmable on
the stored 8-bit planes, §4.5.2) or ``single`` (one pass with the coefficient table in the shader, §4.5.3).
Displacement: :mod:`.displacement_raycast` (tetrahedral and planar ray casting, §5.2) and
:mod:`.displacement_parallax` (POM and bump mapping, the baselines). Each matches a CPU reference
(:mod:`strata.render.software`, :mod:`strata.render.displacement_raycast`); see docs/gpu.md.
"""

from strata.render.gpu.base import clip_matrix
from strata.render.gpu.context import UnsupportedTechnique, create_context
from strata.render.gpu.renderer import TECHNIQUES, GpuRenderer

__all__ = ["TECHNIQUES", "GpuRenderer", "UnsupportedTechnique", "clip_matrix", "create_context"]
