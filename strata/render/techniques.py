"""One registry of every way to draw a frame, looked up by name by the renderers, ``strata render`` and
``strata view``.

A *surface* technique draws meshes: ordinary ones with the Phong material and dynamic-textured ones with
its dynamic-texture method (thesis §4.4–4.5): the CPU reference ``software`` or a GPU technique (``blend``,
``packed``, ``single``); ``raster`` is ``single`` with displacement ignored (each displaced object drawn as its
base mesh), the baseline the meso tier is compared with. A *displacement* technique ray casts displacement-
mapped objects (thesis ch. 5): ``tetra``, ``planar``, ``pom``, ``bump`` on the GPU, ``software-tetra`` on the
CPU. Each technique names its *partner* of the other kind, so any scene can be drawn by any technique: a
surface technique draws the scene's displaced objects with its partner, and the other way round.

Entries name the module that implements them; it is imported only when the technique is first used, so the
CPU techniques run on machines without OpenGL. A new technique is one :func:`register` call here and its
module; the GPU surface modules expose ``GRANULARITIES``, ``check(limits, model, granularity)`` and
``draw(passes, view, obj, granularity)``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Literal

from strata.core.errors import InputError
from strata.render.scene import GRANULARITIES, Granularity

Kind = Literal["surface", "displacement"]


@dataclass(frozen=True)
class Technique:
    """A named way to draw: its ``kind``, whether it needs the ``gpu``, the ``module`` implementing it, the
    ``partner`` technique of the other kind, the dynamic-texture ``granularities`` it does, a summary, and for
    a displacement technique the ``caster`` class in its module (a
    :class:`~strata.render.displacement_volume.DisplacementCaster` made with a GL context or None)."""

    name: str
    kind: Kind
    gpu: bool
    module: str
    partner: str
    summary: str
    granularities: tuple[Granularity, ...] = GRANULARITIES
    caster: str = ""

    def implementation(self) -> ModuleType:
        return importlib.import_module(self.module)

    def caster_class(self) -> type:
        """A displacement technique's ``caster`` class, from its module."""
        return getattr(self.implementation(), self.caster)


REGISTRY: dict[str, Technique] = {}


def register(technique: Technique) -> Technique:
    REGISTRY[technique.name] = technique
    return technique


def technique(name: str, source: str = "--technique") -> Technique:
    """The registered technique ``name``, or :class:`InputError` listing them."""
    if name not in REGISTRY:
        raise InputError(source, "technique", f"expected one of {', '.join(REGISTRY)}, got {name!r}")
    return REGISTRY[name]


def names(kind: Kind | None = None) -> tuple[str, ...]:
    return tuple(n for n, t in REGISTRY.items() if kind is None or t.kind == kind)


register(Technique("software", "surface", False, "strata.render.software", "software-tetra",
                   "CPU reference renderer"))
register(Technique("blend", "surface", True, "strata.render.gpu.blend", "tetra",
                   "multi-pass fixed-function blending (§4.5.1)", ("object",)))
register(Technique("packed", "surface", True, "strata.render.gpu.packed", "tetra",
                   "multi-pass programmable on the 8-bit planes (§4.5.2)", ("object", "vertex")))
register(Technique("single", "surface", True, "strata.render.gpu.single", "tetra",
                   "one pass, coefficient table in the shader (§4.5.3)"))
register(Technique("raster", "surface", True, "strata.render.gpu.single", "raster",
                   "single, displaced objects drawn as their base mesh"))
register(Technique("tetra", "displacement", True, "strata.render.gpu.displacement_raycast", "single",
                   "GPU ray casting through tetrahedral volumes (§5.2.2)", caster="Tetra"))
register(Technique("planar", "displacement", True, "strata.render.gpu.displacement_raycast", "single",
                   "GPU ray casting of one displaced rectangle (§5.2.1)", caster="Planar"))
register(Technique("pom", "displacement", True, "strata.render.gpu.displacement_parallax", "single",
                   "parallax occlusion mapping, 16 steps (baseline)", caster="Pom"))
register(Technique("bump", "displacement", True, "strata.render.gpu.displacement_parallax", "single",
                   "normal mapping on the base mesh (baseline)", caster="Bump"))
register(Technique("software-tetra", "displacement", False, "strata.render.displacement_raycast", "software",
                   "CPU reference of tetra", caster="SoftwareTetra"))
