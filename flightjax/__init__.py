"""flightjax: a differentiable flight-dynamics simulator in JAX.

The public API is re-exported here from private modules (layout: README, "Layout"):

- ``_physics``: the parameters, the state and the one physics kernel (rotations,
  atmosphere, mass, rigid body, surfaces, propellers, engines, governor, jets, thrusters,
  propulsion, YASim's propeller procedures, derivative);
- ``_rollout``: the integrator, the rollout loop, health checks, batches and devices;
- ``_analysis``: trim, linearisation and modes, stall sweeps, oscillation fits;
- ``_identification``: parameter selection, fits, checkpoints, manoeuvres, twins;
- ``_io``: configs, flight data files, JSBSim, the compilation cache, plots;
- ``_solvers``: the Levenberg-Marquardt iteration shared by trim and fit.

Public namespaces: :mod:`flightjax.jsbsim`, :mod:`flightjax.manoeuvres`,
:mod:`flightjax.rotations`, :mod:`flightjax.yasim` (FlightGear YASim aircraft files).
Importing flightjax changes nothing in JAX (no configuration, no devices, no environment);
see :func:`configure_cpu_devices`.
"""

import warnings as _warnings

from . import jsbsim as jsbsim
from . import manoeuvres as manoeuvres
from . import rotations as rotations
from . import yasim as yasim
from ._analysis.linearize import Linearization as Linearization
from ._analysis.linearize import Mode as Mode
from ._analysis.linearize import Modes as Modes
from ._analysis.linearize import linearize as linearize
from ._analysis.linearize import modes as modes
from ._analysis.oscillation import DampedOscillation as DampedOscillation
from ._analysis.oscillation import fit_damped_oscillation as fit_damped_oscillation
from ._analysis.oscillation import phugoid_fit as phugoid_fit
from ._analysis.sweep import Polar as Polar
from ._analysis.sweep import PolarSummary as PolarSummary
from ._analysis.sweep import polar as polar
from ._analysis.sweep import polar_summary as polar_summary
from ._analysis.sweep import polar_table as polar_table
from ._analysis.trim import TrimError as TrimError
from ._analysis.trim import TrimResult as TrimResult
from ._analysis.trim import trim as trim
from ._analysis.trim import trim_solve as trim_solve
from ._compile import COMPILER_OPTIONS as COMPILER_OPTIONS
from ._identification.fit import FitResult as FitResult
from ._identification.fit import IdentifiabilityWarning as IdentifiabilityWarning
from ._identification.fit import fit as fit
from ._identification.fit import make_problem as make_problem
from ._identification.parameters import Param as Param
from ._identification.parameters import ParameterSpace as ParameterSpace
from ._identification.parameters import coefficient_names as coefficient_names
from ._identification.prediction import PredictionError as PredictionError
from ._identification.prediction import prediction_error as prediction_error
from ._identification.twin import synthetic_flight as synthetic_flight
from ._io.config import AircraftConfig as AircraftConfig
from ._io.config import ConfigError as ConfigError
from ._io.config import format_aircraft as format_aircraft
from ._io.config import load_aircraft as load_aircraft
from ._io.config import parse_aircraft as parse_aircraft
from ._io.config import save_aircraft as save_aircraft
from ._io.dataset import FlightDataSet as FlightDataSet
from ._io.flight_data import FlightData as FlightData
from ._io.flight_files import DataRepairWarning as DataRepairWarning
from ._io.flight_files import load_flight as load_flight
from ._io.flight_files import load_flights as load_flights
from ._io.flight_files import read_csv as read_csv
from ._io.flight_files import read_npz as read_npz
from ._io.flight_files import write_csv as write_csv
from ._io.flight_files import write_npz as write_npz
from ._io.plotting import plot_polars as plot_polars
from ._physics.aircraft import Aircraft as Aircraft
from ._physics.atmosphere import Atmosphere as Atmosphere
from ._physics.atmosphere import isa as isa
from ._physics.controls import Controls as Controls
from ._physics.derivative import Loads as Loads
from ._physics.derivative import aircraft_loads as aircraft_loads
from ._physics.derivative import state_derivative as state_derivative
from ._physics.engine import PistonEngine as PistonEngine
from ._physics.engine import YasimElectricEngine as YasimElectricEngine
from ._physics.engine import YasimPistonEngine as YasimPistonEngine
from ._physics.engine import YasimTurbineEngine as YasimTurbineEngine
from ._physics.engine import engine_power_available as engine_power_available
from ._physics.engine import engine_torque as engine_torque
from ._physics.governor import effective_J0 as effective_J0
from ._physics.governor import pitch_rate as pitch_rate
from ._physics.jet import Jet as Jet
from ._physics.mass import MassProperties as MassProperties
from ._physics.mass import mass_properties as mass_properties
from ._physics.propeller import Propeller as Propeller
from ._physics.propeller import efficiency_constants as efficiency_constants
from ._physics.propeller import propeller_forces as propeller_forces
from ._physics.propulsion import PropulsionLoads as PropulsionLoads
from ._physics.propulsion import propulsion_loads as propulsion_loads
from ._physics.rigid_body import angular_acceleration as angular_acceleration
from ._physics.rigid_body import angular_momentum_w as angular_momentum_w
from ._physics.rigid_body import kinetic_energy as kinetic_energy
from ._physics.state import State as State
from ._physics.surface import Surface as Surface
from ._physics.surface import deflected_axes as deflected_axes
from ._physics.surface import stall_factor as stall_factor
from ._physics.surface import surface_force as surface_force
from ._physics.surface import surface_loads as surface_loads
from ._physics.thruster import Thruster as Thruster
from ._rollout.batch import polar_batch as polar_batch
from ._rollout.batch import simulate_batch as simulate_batch
from ._rollout.devices import configure_cpu_devices as configure_cpu_devices
from ._rollout.health import Envelope as Envelope
from ._rollout.health import SimStatus as SimStatus
from ._rollout.health import SimulationError as SimulationError
from ._rollout.health import check_status as check_status
from ._rollout.integrator import rk4_step as rk4_step
from ._rollout.integrator import rk4_step_looped as rk4_step_looped
from ._rollout.simulate import flight_status as flight_status
from ._rollout.simulate import simulate as simulate
from ._rollout.simulate import simulate_checked as simulate_checked
from ._rollout.simulate import simulate_step as simulate_step
from ._rollout.simulate import simulate_with_status as simulate_with_status
from ._validation import InputError as InputError

__version__ = "0.2.0"

#: Names of the previous release, kept for one release: old name -> new name.
_DEPRECATED = {
    "loads": "aircraft_loads",           # forces and torques (it read like "load a file")
    "loads_aircraft": "parse_aircraft",  # read a config from a string
    "dumps_aircraft": "format_aircraft",  # write a config to a string
    "step": "simulate_step",             # one RK4 step (manoeuvres.step is an input)
}


def __getattr__(name):
    if name in _DEPRECATED:
        new = _DEPRECATED[name]
        _warnings.warn(f"flightjax.{name} is deprecated; use flightjax.{new}",
                       DeprecationWarning, stacklevel=2)
        return globals()[new]
    raise AttributeError(f"module 'flightjax' has no attribute {name!r}")
