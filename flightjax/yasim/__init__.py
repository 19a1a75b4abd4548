"""Import FlightGear YASim aircraft files (YASim 2020.3 behaviour; docs/yasim.md).

``model = flightjax.yasim.parse("c172.xml")`` reads a file safely (defusedxml: no DTD,
entities or external references; every problem an :class:`~flightjax.InputError` naming
file, line, element and attribute) into a static :class:`Structure` and a
:class:`Numbers` pytree (the file's numbers in SI units). From them, as pure functions
(numpy in float64 for concrete numbers, jax.numpy where traced: differentiable and
``vmap``-able over variants of the numbers; docs/yasim.md, section 3):

- :func:`surfaces`: every aerodynamic surface YASim builds, in flightjax's frames, before
  its solver (:func:`apply_solution` applies the solved drag factor, lift ratio and tail
  incidence);
- :func:`mass_model`: YASim's point masses, CG, and inertia (its own and the true one);
  :func:`equivalent_point_masses`: six positive masses with the same mass, CG and tensor;
- :func:`summary`, :func:`m_table`: what ``yasim -test`` and ``yasim -m`` print;
- :func:`evaluate`, :func:`configuration_values`: the control mapping;
  :func:`channel_of`: FlightGear properties -> flightjax control channels and signs;
- :func:`thruster_frames`: where the propellers, jets and thrusters push and weigh;
- :func:`solve`: YASim's solver as one root-finding problem (:class:`SolveResult`:
  the :class:`Solution`, its residuals; :func:`failure`, :func:`diagnose`,
  :func:`yasim_path` for YASim's messages), differentiable and ``vmap``-able;
- :func:`load` / :func:`build`: the :class:`~flightjax.Aircraft` YASim flies, with the
  solver's results (solved by default, or given as a :class:`Solution`);
- :func:`g_table`, :func:`d_table`, :func:`format_test_report`: what ``yasim -g``, ``-d``
  and ``-test`` print (docs/yasim.md, section 13).
"""

from ._build import Solution as Solution
from ._build import SolveError as SolveError
from ._build import YasimAircraft as YasimAircraft
from ._build import build as build
from ._build import load as load
from ._controls import CONTROL_NAMES as CONTROL_NAMES
from ._controls import ELEVATOR_TRIM as ELEVATOR_TRIM
from ._controls import ENGINE_CHANNELS as ENGINE_CHANNELS
from ._controls import FLIGHT_CHANNELS as FLIGHT_CHANNELS
from ._controls import Channel as Channel
from ._controls import ControlStructure as ControlStructure
from ._controls import canonical_property as canonical_property
from ._controls import channel_of as channel_of
from ._controls import configuration_values as configuration_values
from ._controls import control_range as control_range
from ._controls import evaluate as evaluate
from ._controls import inputs_from_channels as inputs_from_channels
from ._controls import output_clamp as output_clamp
from ._geometry import SurfaceInfo as SurfaceInfo
from ._geometry import ThrusterFrames as ThrusterFrames
from ._geometry import YasimSurfaces as YasimSurfaces
from ._geometry import apply_solution as apply_solution
from ._geometry import surface_layout as surface_layout
from ._geometry import surfaces as surfaces
from ._geometry import thruster_frames as thruster_frames
from ._mass import CONFIGURATIONS as CONFIGURATIONS
from ._mass import MassModel as MassModel
from ._mass import equivalent_point_masses as equivalent_point_masses
from ._mass import mass_model as mass_model
from ._model import Numbers as Numbers
from ._model import Structure as Structure
from ._model import YasimModel as YasimModel
from ._model import parse as parse
from ._model import parse_text as parse_text
from ._solver import CONDITIONS as CONDITIONS
from ._solver import RunLoads as RunLoads
from ._solver import SolveResult as SolveResult
from ._solver import diagnose as diagnose
from ._solver import failure as failure
from ._solver import residuals as residuals
from ._solver import runs as runs
from ._solver import solve as solve
from ._solver import solve_numbers as solve_numbers
from ._solver import yasim_path as yasim_path
from ._summary import Summary as Summary
from ._summary import WingSummary as WingSummary
from ._summary import m_table as m_table
from ._summary import summary as summary
from ._tables import d_table as d_table
from ._tables import format_d_table as format_d_table
from ._tables import format_g_table as format_g_table
from ._tables import format_test_report as format_test_report
from ._tables import g_table as g_table
from ._tables import max_thrust as max_thrust
from ._xml import MAX_FILE_BYTES as MAX_FILE_BYTES
from ._xml import YasimWarning as YasimWarning

__all__ = [
    "load", "build", "Solution", "YasimAircraft", "solve", "solve_numbers", "SolveResult",
    "SolveError", "RunLoads", "CONDITIONS", "residuals", "runs", "failure", "diagnose",
    "yasim_path", "parse", "parse_text", "YasimModel",
    "Structure", "Numbers", "YasimWarning", "g_table", "d_table", "max_thrust",
    "format_g_table", "format_d_table", "format_test_report",
    "MAX_FILE_BYTES", "surfaces", "surface_layout", "apply_solution", "YasimSurfaces",
    "SurfaceInfo", "thruster_frames", "ThrusterFrames", "mass_model", "MassModel",
    "equivalent_point_masses", "CONFIGURATIONS", "summary", "Summary", "WingSummary",
    "m_table", "evaluate", "configuration_values", "ControlStructure", "CONTROL_NAMES",
    "control_range", "output_clamp", "ELEVATOR_TRIM", "Channel", "channel_of",
    "canonical_property", "inputs_from_channels", "FLIGHT_CHANNELS", "ENGINE_CHANNELS",
]
