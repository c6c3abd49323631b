"""herringbone engine: nonlinear dynamics of double-helical planetary gear sets (see MODEL.md)."""

from .errors import InputError as InputError
from .gearset import GearSet as GearSet, load_gearset as load_gearset, gearset_from_mapping as gearset_from_mapping
from .geometry import geometry as geometry
from .assembly import assemble as assemble, static_solution as static_solution
from .simulate import simulate as simulate

__version__ = "0.1.0"
