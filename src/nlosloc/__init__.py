"""nlosloc: find a sound source around the corner.

Diffraction- and reflection-aware robot audition, fused with an RGB-D camera's
detections in a grid recursive Bayesian estimator.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("nlosloc")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
