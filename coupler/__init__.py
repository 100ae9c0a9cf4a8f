"""demlbm's coupling of LIGGGHTS (DEM) and the lattice Boltzmann fluid (:mod:`lbm`)."""

import lbm  # noqa: F401  (sets the kernel cache directory, see lbm/__init__.py)
