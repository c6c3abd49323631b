"""Taichi kernels of the ensemble integrator (CPU backend).

Only kernel code lives here; the numpy-side driver that packs parameters, calls the kernels and reduces
their output is :mod:`herringbone.integrate.ensemble`. Importing this package does not initialise Taichi.
"""

from herringbone.integrate.kernels.rk4 import KernelShape as KernelShape
from herringbone.integrate.kernels.rk4 import get_kernel as get_kernel
from herringbone.integrate.kernels.rk4 import param_layout as param_layout
