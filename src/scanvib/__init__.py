"""scanvib: oscillation suppression for contact-scanning probes.

Model, controller and simulator of Wang, Shu and Wang, "Research on
Oscillation Suppression Control Method for Contact Scanning Motion",
Processes 12 (2024) 2757.
"""

from __future__ import annotations

from scanvib.kernel_cache import use_source_keyed_numba_cache
from scanvib.version import __version__

use_source_keyed_numba_cache()

__all__ = ["__version__"]
