"""herringbone engine: nonlinear dynamics of double-helical planetary gear sets (see docs/model.md)."""

from herringbone.errors import InputError as InputError
from herringbone.parameters.gearset import GearSet as GearSet, load_gearset as load_gearset, gearset_from_mapping as gearset_from_mapping
from herringbone.model.geometry import geometry as geometry
from herringbone.model.assembly import assemble as assemble, static_solution as static_solution
from herringbone.integrate.simulate import simulate as simulate

__version__ = "0.1.0"
