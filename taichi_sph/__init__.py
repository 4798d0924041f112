"""taichi-sph: particle-based fluids (Müller et al. 2003 and beyond) in Taichi."""
import os

# Taichi prints a banner on import; our stdout carries TOML and JSON, so keep it quiet.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

__version__ = "0.1.0"
