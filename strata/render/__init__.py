"""Render: drawing scenes of ordinary, dynamic-textured and displaced objects (thesis §4.4–4.6, ch. 5).

:mod:`.scene` is what is drawn; :mod:`.techniques` names every way to draw it and :mod:`.frame_renderer` is
the one front that draws with any of them. The CPU references (:mod:`.software`, :mod:`.displacement_raycast`)
and the GPU techniques (:mod:`.gpu`) share :mod:`.sampling`, :mod:`.frame` and :mod:`.displacement_volume`;
:mod:`.vdtm` is the view-dependent texture mapping baseline and :mod:`.preview` quick shaded meshes."""
