"""``strata edit-tracks``: a window to inspect point tracks and edit them and their triangulation.

The thesis's structure-from-motion system (§6.1.1, Fig 6.2) had a GUI where a person looks through the
tracked frames, removes bad tracks, and corrects the Delaunay triangulation that becomes the surface, before
and after rerunning the factorization. This is that tool. The editing logic lives in
:class:`TrackEditorState`, a plain class with one method per action, so it is tested without a window; the
window (:func:`run_track_editor`) only maps events to those methods and draws.

Drawn: the current frame (dimmed), each point tracked in it as a marker (lost ones hidden; the selected one
larger and magenta, the points clicked for A cyan, or all coloured green→red by residual after R with C on),
the triangulation as orange lines over the points' positions in this frame or their mean positions (M
toggles; ``--mean`` starts with the mean), the selected triangle in magenta, the selected track's trail over
all frames in yellow (L toggles), and after a rerun each point's reprojection as a small white marker. The
window title is the status line: frame k/M (k counted from 0) and its file, points, selected, triangles,
residual RMS of the last rerun, and the last action's message.

Mouse and keys: ←/→ (or the wheel: down is next) change frame, Home/End go to the first/last. Left-click
selects the nearest point within 12 window pixels (and remembers it for A); with T held, a left-click instead
selects the triangle under the pointer. Left-drag from a point moves it in the current frame only.
Delete/Backspace removes the selected track and its triangles. F flips the triangulation edge nearest the
last click. A adds a triangle from the last three clicked points. X deletes the selected triangle. R reruns
the orthographic factorization on the edited tracks; C colours points by its residual. S saves the edited
tracks and faces (atomically). P saves a screenshot. Esc or Q closes (unsaved edits are reported on stdout).

Edits that need geometry (add, flip) are checked at the points' mean positions, the positions the
triangulation is defined over, whichever positions are drawn.
"""
