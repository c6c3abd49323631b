"""herringbone engine: nonlinear dynamics of double-helical planetary gear sets (see docs/model.md)."""

from herringbone.errors import InputError as InputError
from herringbone.integrate.simulate import simulate as simulate
from herringbone.model.assembly import assemble as assemble
from herringbone.model.assembly import static_solution as static_solution
from herringbone.model.geometry import geometry as geometry
from herringbone.parameters.gearset import GearSet as GearSet
from herringbone.parameters.loading import gearset_from_mapping as gearset_from_mapping
from herringbone.parameters.loading import load_gearset as load_gearset

__version__ = "0.1.0"
