"""The solvers, by the name `simulation.solver` gives them."""
from .dfsph import DFSPH
from .flip import FLIP
from .muller03 import Muller03
from .pbf import PBF

SOLVERS = {cls.name: cls for cls in (Muller03, PBF, DFSPH, FLIP)}
