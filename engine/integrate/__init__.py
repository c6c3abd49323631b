"""Time integration: the reductions every integrator follows (metrics), the one-variant numpy reference,
the Taichi ensemble driver and its kernels (``kernels/``), and ``simulate``, a batch in and a table out."""
