"""Browser viewer of a herringbone planetary set: ``herringbone view DIR`` or ``herringbone view GEARSET``.

:mod:`herringbone.viewer.teeth` builds the tooth geometry from the parameters, :mod:`herringbone.viewer.animation`
the motion, the mesh-force colours and the markers, :mod:`herringbone.viewer.app` the viser server and its GUI.
"""
