"""Control inputs for flight tests: pulses, steps, ramps, doublets, 3-2-1-1s, throttle
steps and stall entries, combined with ``+`` and sampled onto a time grid."""

from ._identification.manoeuvres import CHANNEL_RANGES as CHANNEL_RANGES
from ._identification.manoeuvres import Manoeuvre as Manoeuvre
from ._identification.manoeuvres import Pulse as Pulse
from ._identification.manoeuvres import Ramp as Ramp
from ._identification.manoeuvres import doublet as doublet
from ._identification.manoeuvres import input_3211 as input_3211
from ._identification.manoeuvres import pulse as pulse
from ._identification.manoeuvres import ramp as ramp
from ._identification.manoeuvres import stall_entry as stall_entry
from ._identification.manoeuvres import step as step
from ._identification.manoeuvres import throttle_step as throttle_step

__all__ = ["CHANNEL_RANGES", "Manoeuvre", "Pulse", "Ramp", "doublet", "input_3211", "pulse",
           "ramp", "stall_entry", "step", "throttle_step"]
