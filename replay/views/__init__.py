"""Views of a run for other tools: ParaView (VTK series) and Foxglove (an MCAP scene).

One module per viewer; both read a log through :mod:`sim.log` and see the grains through
:class:`FrameView` (displacement from the first frame, region from the monitor's layout), so
the two views colour the same grain the same way.

==================  ================================================================
:mod:`.frames`      :class:`FrameView`, :func:`frame_views` (every N-th frame)
:mod:`.vtk`         :func:`export_vtk`: grains and contacts per frame, a ``.pvd`` series
:mod:`.foxglove`    :func:`write_view`: scene, metrics and alarm channels (foxglove-sdk)
==================  ================================================================

The package imports nothing itself, so the ``log`` command group (:mod:`.cli`) loads without
mcap or meshio; import the modules you use.
"""
