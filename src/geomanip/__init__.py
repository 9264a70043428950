"""geomanip: robot manipulation driven by geometric constraints between object parts."""

from geomanip.errors import GeomanipError

__all__ = ["GeomanipError", "__version__"]
__version__ = "0.1.0"
