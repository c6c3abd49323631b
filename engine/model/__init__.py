"""The model of ``docs/model.md``: geometry, mesh stiffness, phasing, assembly of the equations of
motion, modes and derived quantities. Plain numpy/scipy; no Taichi."""
