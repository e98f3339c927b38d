"""railobs: running-gear dynamics and wheel-rail adhesion.

The library holds the contact laws (:mod:`railobs.contact`), the plant
models (:mod:`railobs.plants`), the integrator, the run-file format and the
configuration checks. It never imports CAN, Zenoh or the simulator.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("railobs")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
