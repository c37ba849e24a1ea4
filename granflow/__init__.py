"""granflow: 2D granular shear flows, a numba DEM and gradient-aware coarse graining.

Subpackages
-----------
granflow.dem
    The simulator (plane shear of frictional disks between bumpy walls); writes run directories.
granflow.cg
    Coarse graining of any run directory that follows the schema in :mod:`granflow.schema`;
    it never imports :mod:`granflow.dem`.
granflow.study
    The Artoni & Richard (2015) study: scale dependence, dissipation checks, figures.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("granflow")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
