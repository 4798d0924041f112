"""The solvers, by the name `simulation.solver` gives them."""
from .muller03 import Muller03

SOLVERS = {cls.name: cls for cls in (Muller03,)}
