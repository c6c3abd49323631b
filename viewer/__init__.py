"""Browser viewer of a herringbone planetary set: ``herringbone view DIR`` or ``herringbone view GEARSET``.

:mod:`herringbone.herringbone.viewer.teeth` builds the tooth geometry from the parameters, :mod:`herringbone.herringbone.viewer.animation` the motion,
the mesh-force colours and the markers, :mod:`herringbone.herringbone.viewer.app` the viser server and its GUI.
"""
