"""JSBSim, the independent reference simulator: record flights, trims and linearisations with it.

Needs the ``jsbsim`` package (``pip install "flightjax[jsbsim]"``).
"""

from ._io.jsbsim import SIGNS as SIGNS
from ._io.jsbsim import JSBSimTrimError as JSBSimTrimError
from ._io.jsbsim import linearize as linearize
from ._io.jsbsim import record as record
from ._io.jsbsim import record_phugoid as record_phugoid
from ._io.jsbsim import steps_per_second as steps_per_second
from ._io.jsbsim import trim_point as trim_point

__all__ = ["SIGNS", "JSBSimTrimError", "linearize", "record", "record_phugoid", "steps_per_second",
           "trim_point"]
