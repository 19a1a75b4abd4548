"""flightjax: a differentiable flight-dynamics simulator in JAX.

The public API is re-exported here; the modules are named after the physics they hold.
"""

from . import jsbsim as jsbsim
from . import manoeuvres as manoeuvres
from . import rotations as rotations
from ._validation import InputError as InputError
from .aircraft import Aircraft as Aircraft
from .atmosphere import Atmosphere as Atmosphere
from .atmosphere import isa as isa
from .config import AircraftConfig as AircraftConfig
from .config import ConfigError as ConfigError
from .config import dumps_aircraft as dumps_aircraft
from .config import load_aircraft as load_aircraft
from .config import loads_aircraft as loads_aircraft
from .config import save_aircraft as save_aircraft
from .controls import Controls as Controls
from .data import FlightData as FlightData
from .data_io import DataRepairWarning as DataRepairWarning
from .data_io import load_flight as load_flight
from .data_io import load_flights as load_flights
from .data_io import read_csv as read_csv
from .data_io import read_npz as read_npz
from .data_io import write_csv as write_csv
from .data_io import write_npz as write_npz
from .dataset import FlightDataSet as FlightDataSet
from .dynamics import Loads as Loads
from .dynamics import loads as loads
from .dynamics import state_derivative as state_derivative
from .engine import PistonEngine as PistonEngine
from .engine import engine_power_available as engine_power_available
from .engine import engine_torque as engine_torque
from .fit import FitResult as FitResult
from .fit import IdentifiabilityWarning as IdentifiabilityWarning
from .fit import fit as fit
from .fit import make_problem as make_problem
from .governor import effective_J0 as effective_J0
from .governor import pitch_rate as pitch_rate
from .health import Envelope as Envelope
from .health import SimStatus as SimStatus
from .health import SimulationError as SimulationError
from .health import check_status as check_status
from .health import flight_status as flight_status
from .health import simulate_checked as simulate_checked
from .health import simulate_with_status as simulate_with_status
from .integrator import rk4_step as rk4_step
from .integrator import rk4_step_looped as rk4_step_looped
from .linearize import Linearization as Linearization
from .linearize import Mode as Mode
from .linearize import linearize as linearize
from .linearize import modes as modes
from .mass import MassProperties as MassProperties
from .mass import mass_properties as mass_properties
from .oscillation import fit_damped_oscillation as fit_damped_oscillation
from .oscillation import phugoid_fit as phugoid_fit
from .parallel import configure_cpu_devices as configure_cpu_devices
from .parallel import polar_batch as polar_batch
from .parallel import simulate_batch as simulate_batch
from .parameters import Param as Param
from .parameters import ParameterSpace as ParameterSpace
from .parameters import coefficient_names as coefficient_names
from .plotting import plot_polars as plot_polars
from .propeller import Propeller as Propeller
from .propeller import efficiency_constants as efficiency_constants
from .propeller import propeller_forces as propeller_forces
from .propulsion import PropulsionLoads as PropulsionLoads
from .propulsion import propulsion_loads as propulsion_loads
from .rigid_body import angular_acceleration as angular_acceleration
from .rigid_body import angular_momentum_w as angular_momentum_w
from .rigid_body import kinetic_energy as kinetic_energy
from .simulate import simulate as simulate
from .simulate import step as step
from .state import State as State
from .surface import Surface as Surface
from .surface import deflected_axes as deflected_axes
from .surface import stall_factor as stall_factor
from .surface import surface_force as surface_force
from .surface import surface_loads as surface_loads
from .sweep import Polar as Polar
from .sweep import PolarSummary as PolarSummary
from .sweep import polar as polar
from .sweep import polar_summary as polar_summary
from .sweep import polar_table as polar_table
from .trim import TrimError as TrimError
from .trim import TrimResult as TrimResult
from .trim import trim as trim
from .trim import trim_solve as trim_solve
from .twin import synthetic_flight as synthetic_flight

__version__ = "0.1.0"

# One CPU device per core (or FLIGHTJAX_CPU_DEVICES=N) for the batched entry points, unless
# the count was chosen already or JAX has started; see parallel.default_cpu_devices and
# docs/performance.md. Must take effect before JAX starts its backends.
from .parallel import default_cpu_devices as _default_cpu_devices  # noqa: E402

_default_cpu_devices()
