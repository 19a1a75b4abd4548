"""A YASim aircraft as a flightjax :class:`~flightjax.Aircraft` (docs/yasim.md, section 11).

:func:`build` is pure and traceable in the file's numbers (and in the solution): the
surfaces (:func:`~flightjax.yasim.surfaces` with the solver's drag factor, lift ratio and
tail incidence applied), the mass model of one configuration (a point mass at YASim's CG
carrying its total mass, and YASim's inertia tensor, which positive point masses cannot
always reproduce, as the aircraft's inertia offset, docs/model.md equation 2.2a), the
control map (YASim's ``<control-input>`` routing, flightjax's channels feeding the
properties they carry and every other property held at the configuration's value) and the
reference geometry (wing area, MAC, span). :func:`load` reads a file and builds it.
"""

from __future__ import annotations

import dataclasses
import os
import re
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.control_map import CHANNELS, ControlMap
from .._physics.surface import STATIC_FIELDS, YASIM_TERMS, Surface
from .._validation import InputError, is_concrete
from ._controls import channel_of, configuration_values, evaluate
from ._geometry import YASIM_TO_FRD, apply_solution, surface_layout, surfaces
from ._mass import mass_model
from ._model import Numbers, YasimModel, array_namespace, parse
from ._propulsion import propulsion
from ._summary import summary

__all__ = ["Solution", "YasimAircraft", "SolveError", "build", "load", "control_map",
           "surface_names", "parts", "assemble", "BuildParts"]



class Solution(eqx.Module):
    """The five results of YASim's solver (docs/yasim.md, section 11), array leaves:

    - `drag`: the drag factor (the ``yasim -test`` "Drag Coefficient" / 1000);
    - `lift`: the lift ratio ("Lift Ratio");
    - `aoa`: rad, the cruise angle of attack ("Cruise AoA");
    - `tail`: rad, the tail incidence ("Tail Incidence"; with an INCIDENCE control input on
      the hstab it is that property's value);
    - `elevator`: the approach elevator ("Approach Elevator", the value of
      ``/controls/flight/elevator-trim``, FlightGear's sign: positive nose down).
    """

    drag: jax.Array = eqx.field(converter=jnp.asarray)
    lift: jax.Array = eqx.field(converter=jnp.asarray)
    aoa: jax.Array = eqx.field(converter=jnp.asarray, default=0.0)
    tail: jax.Array = eqx.field(converter=jnp.asarray, default=0.0)
    elevator: jax.Array = eqx.field(converter=jnp.asarray, default=0.0)

    @classmethod
    def parse(cls, text: str) -> Solution:
        """From ``"drag=15.683e-3,lift=114.231,aoa=0.58,tail=-1.46,elevator=-0.916"``:
        `aoa` and `tail` in degrees, `drag` as the factor (the printed coefficient / 1000;
        ``drag_coefficient=15.683`` gives the printed value itself). Unknown keys, missing
        `drag` or `lift`, and non-numbers are :class:`flightjax.InputError`\\ s."""
        values = {}
        for part in filter(None, (p.strip() for p in text.split(","))):
            key, sep, val = part.partition("=")
            key = key.strip()
            try:
                number = float(val)
            except ValueError:
                number = None
            if not sep or number is None or not np.isfinite(number):
                raise InputError(f"--solution: {part!r} is not key=number")
            values[key] = number
        if "drag_coefficient" in values:
            values["drag"] = values.pop("drag_coefficient") / 1000.0
        unknown = sorted(set(values) - {"drag", "lift", "aoa", "tail", "elevator"})
        if unknown:
            raise InputError(f"--solution: unknown key(s) {unknown}; the keys are drag "
                             "(or drag_coefficient), lift, aoa (deg), tail (deg), elevator")
        for key in ("drag", "lift"):
            if key not in values:
                raise InputError(f"--solution: {key}= is missing")
        return cls(drag=values["drag"], lift=values["lift"],
                   aoa=np.deg2rad(values.get("aoa", 0.0)),
                   tail=np.deg2rad(values.get("tail", 0.0)),
                   elevator=values.get("elevator", 0.0))

    @classmethod
    def from_test_output(cls, text: str) -> Solution:
        """From the summary that ``yasim FILE -test`` prints (its five solution lines;
        note their limited precision)."""
        def number(label):
            m = re.search(rf"^{label}\s*:\s*([-+0-9.eE]+)", text, re.M)
            if m is None:
                raise InputError(f"yasim output: no {label!r} line")
            return float(m.group(1))

        return cls(drag=number("Drag Coefficient") / 1000.0, lift=number("Lift Ratio"),
                   aoa=np.deg2rad(number("Cruise AoA")),
                   tail=np.deg2rad(number("Tail Incidence")),
                   elevator=number("Approach Elevator"))


def surface_names(model: YasimModel) -> tuple[str, ...]:
    """A name per surface: ``wing.s3.left``, ``hstab.s0.right``, ``vstab[1].s2``,
    ``fuselage[0].s5``, ``weight[2]``, ``gear[1]`` (fit patterns: ``wing*.c0``)."""
    names = []
    for info in surface_layout(model.structure):
        if info.kind in ("weight", "gear"):
            names.append(info.owner)
            continue
        side = "" if info.side == "single" else f".{info.side}"
        names.append(f"{info.owner}.s{info.segment}{side}")
    return tuple(names)


def _held_values(model: YasimModel, numbers: Numbers, configuration: str | None,
                 solution: Solution):
    """Property -> value of the configuration (the solver's), or {} for none."""
    if configuration in (None, "empty"):
        return {}
    return configuration_values(model.structure.controls, numbers, configuration,
                                elevator=solution.elevator, tail_incidence=solution.tail)


def control_map(model: YasimModel, numbers: Numbers | None = None,
                configuration: str | None = "approach", solution: Solution | None = None,
                *, channels: bool = True) -> ControlMap:
    """The kernel's :class:`~flightjax._physics.control_map.ControlMap` of a file.

    With `channels`, every property that carries a flightjax control channel
    (``/controls/flight/elevator`` -> ``elevator`` with FlightGear's sign, ...) reads it;
    every other property is held at its value in `configuration` (``"approach"``,
    ``"cruise"``: what YASim's solver sets; None: none), and a property that is neither
    contributes 0, as in YASim. Without `channels` every property is held at the
    configuration's value (the configuration exactly as YASim's solver runs it).
    """
    numbers = model.numbers if numbers is None else numbers
    solution = Solution(drag=1.0, lift=1.0) if solution is None else solution
    ctl = model.structure.controls
    held = _held_values(model, numbers, configuration, solution)
    xp = array_namespace(numbers, solution)
    dtype = numbers.airplane["mass"].dtype
    M = numbers.mappings
    channel, scale, value, active = [], [], [], []
    for m in ctl.mappings:
        ch = channel_of(m.property) if channels else None
        name = ch.name if ch is not None else ""
        if name and name in CHANNELS:
            channel.append((name, -1 if ch.engine is None else ch.engine))
            scale.append(ch.sign)
            value.append(0.0)
            active.append(1.0)
        else:
            channel.append(("", -1))
            scale.append(1.0)
            v = held.get(m.property)
            value.append(0.0 if v is None else v)
            active.append(0.0 if v is None else 1.0)
    n_s = len(surface_layout(model.structure))
    layout = surface_layout(model.structure)
    routes = {
        "flap": tuple((i.flap_output, 1 if i.side == "right" else 0) for i in layout),
        "spoiler": tuple((i.spoiler_output, 1 if i.side == "right" else 0) for i in layout),
        "slat": tuple((i.slat_output, 0) for i in layout),
        "incidence": tuple((i.incidence_output, 0) for i in layout),
    }
    rng = np.deg2rad(np.array([-20.0, 20.0]))
    inc_range = xp.asarray(np.broadcast_to(rng, (n_s, 2)).copy(), dtype)

    def arr(xs):
        return xp.stack([xp.asarray(x, dtype) for x in xs]) if xs else xp.zeros((0,), dtype)

    return ControlMap(
        channel=tuple(channel), scale=arr(scale), value=arr(value), active=arr(active),
        src0=xp.asarray(M["src0"], dtype), src1=xp.asarray(M["src1"], dtype),
        dst0=xp.asarray(M["dst0"], dtype), dst1=xp.asarray(M["dst1"], dtype),
        square=tuple(m.square for m in ctl.mappings),
        invert=tuple(m.invert for m in ctl.mappings),
        split=tuple(m.split for m in ctl.mappings),
        output=tuple(m.output for m in ctl.mappings), n_outputs=len(ctl.outputs),
        surface_parts=routes, incidence_range=inc_range,
        thruster_parts=_thruster_parts(model.structure))


#: YASim's controls of propellers, jets and thrusters -> the kernel's propulsion control
#: (docs/model.md, equation 3.13). ADVANCE, a governed propeller's speed lever, is read by
#: the tool's tables only (:mod:`flightjax.yasim._tables`): in flight flightjax's governor
#: targets ``Controls.prop_speed_target`` (or max-rpm).
_THRUSTER_CONTROLS = {
    "THROTTLE": "throttle", "MIXTURE": "mixture", "CONDLEVER": "condition",
    "STARTER": "starter", "MAGNETOS": "magnetos", "REHEAT": "reheat", "BOOST": "boost",
    "WASTEGATE": "wastegate", "PROPPITCH": "pitch_command", "PROPFEATHER": "prop_feather",
    "VECTOR": "thrust_vector", "REVERSE_THRUST": "reverse_thrust", "ADVANCE": "advance"}


def _thruster_parts(structure) -> dict:
    """``(kind, control) -> (outputs, lo, hi)``, `kind` ``"propellers"``, ``"jets"`` or
    ``"thrusters"``: for each propulsion control that some element of a kind has an
    output for, the output driving each element of that kind (-1: none; the element keeps
    the control's default, 0 for the throttle) and YASim's clamp of the control. A later
    output of the same control on the same element wins, as in YASim."""
    from ._controls import control_range

    ctl = structure.controls
    kinds = {"propeller": "propellers", "jet": "jets", "thruster": "thrusters"}
    count = {k: sum(t.kind == k for t in structure.thrusters) for k in kinds}
    found: dict = {}
    for o, out in enumerate(ctl.outputs):
        obj = ctl.objects[out.object]
        field = _THRUSTER_CONTROLS.get(out.control)
        if obj.kind in kinds and field is not None:
            element = structure.thrusters[obj.index].row
            found.setdefault((kinds[obj.kind], field), ({}, out.control))[0][element] = o
    return {key: (tuple(els.get(i, -1) for i in range(count[key[0][:-1]])),
                  *control_range(control))
            for key, (els, control) in found.items()}


def _gear_extension(model, numbers, configuration, solution):
    """Each gear's extension (n_gear,) in the configuration (1 without an EXTEND input)."""
    layout = [i for i in surface_layout(model.structure) if i.kind == "gear"]
    xp = array_namespace(numbers, solution)
    dtype = numbers.airplane["mass"].dtype
    if not layout:
        return xp.zeros((0,), dtype)
    held = _held_values(model, numbers, configuration, solution)
    left, _ = evaluate(model.structure.controls, numbers.mappings, held)
    ext = [xp.clip(left[i.extend_output], 0.0, 1.0) if i.extend_output >= 0
           else xp.asarray(1.0, dtype) for i in layout]
    return xp.stack([xp.asarray(e, dtype) for e in ext])


def build(model: YasimModel, solution: Solution, configuration: str = "approach",
          numbers: Numbers | None = None, *, held: str | None = None,
          channels: bool = True) -> Aircraft:
    """The flightjax :class:`~flightjax.Aircraft` of a YASim model (pure, traceable in
    `numbers` and `solution`; docs/yasim.md, section 11).

    **Arguments:**

    - `model`: a parsed file (:func:`flightjax.yasim.parse`).
    - `solution`: the solver's five results (:class:`Solution`).
    - `configuration`: the mass state and the held controls: ``"approach"`` (what
      ``yasim -m`` and ``-test`` show), ``"cruise"`` or ``"empty"``.
    - `numbers`: the file's numbers (default the model's; a traced or batched variant).
    - `held`: the configuration whose control settings the control map holds (default
      `configuration`; ``yasim -g -cruise`` holds the cruise settings with the approach
      masses).
    - `channels`: False: every control property is held, none reads flightjax's
      :class:`~flightjax.Controls` (the configuration exactly as YASim's solver runs it).

    The propellers (with their engines), jets and thrusters are built from the file's
    concrete numbers (:mod:`flightjax.yasim._propulsion`): array leaves of the aircraft,
    not traced back to `numbers`.
    """
    numbers = model.numbers if numbers is None else numbers
    return assemble(model, numbers, parts(model, numbers, configuration), solution,
                    configuration, held=held, channels=channels)


class BuildParts(NamedTuple):
    """What :func:`build` computes before the solution enters: the surfaces before the
    solver (:func:`~flightjax.yasim.surfaces`), the mass model and the ``-test`` summary of
    a configuration. (YASim's solver computes them once and varies only the solution.)"""

    surfaces: Any
    mass: Any
    summary: Any


def parts(model: YasimModel, numbers: Numbers, configuration: str) -> BuildParts:
    """The solution-independent :class:`BuildParts` of :func:`build`."""
    st = model.structure
    mm = mass_model(st, numbers, configuration)
    return BuildParts(surfaces(st, numbers, configuration), mm,
                      summary(st, numbers, configuration, mass=mm))


def assemble(model: YasimModel, numbers: Numbers, p: BuildParts, solution: Solution,
             configuration: str, *, held: str | None = None,
             channels: bool = True) -> Aircraft:
    """:func:`build` from its :class:`BuildParts` (the solution applied, the control map)."""
    st = model.structure
    s = apply_solution(p.surfaces, solution.drag, solution.lift, solution.tail,
                       tail_incidence_on_surface=st.controls.tail_incidence_property is None)
    xp = array_namespace(s, solution)
    layout = surface_layout(st)
    gear = np.array([i.kind == "gear" for i in layout])
    if gear.any():
        ext = _gear_extension(model, numbers, configuration, solution)
        idx = np.cumsum(gear) - 1
        scale = xp.where(xp.asarray(gear), ext[np.where(gear, idx, 0)], 1.0)
        s = eqx.tree_at(lambda t: t.c0, s, s.c0 * scale)
    fields = {"position_b": s.position_b, "axes_b": s.axes_b, "c0": s.c0, "cz": s.cz,
              "cz0": s.cz0, "stall_alpha": s.stall_alpha, "stall_width": s.stall_width,
              "stall_peak": s.stall_peak,
              "control_gain": xp.zeros((len(layout), 4), s.c0.dtype)}
    fields |= {f: getattr(s, f) if f != "flap_effectiveness" else xp.ones_like(s.c0)
               for f in YASIM_TERMS}
    stack = _surface_stack(fields)
    mm, sm = p.mass, p.summary
    flip = xp.asarray(YASIM_TO_FRD, mm.cg.dtype)
    cg_b = mm.cg * flip
    inertia_b = mm.inertia * flip[:, None] * flip[None, :]
    area = xp.where(sm.wing.area > 0, sm.wing.area, 1.0)
    pr = propulsion(model)
    ac = Aircraft(masses=xp.reshape(mm.total, (1,)), mass_positions_b=cg_b[None],
                  surfaces=stack,
                  control_map=control_map(model, numbers,
                                          configuration if held is None else held, solution,
                                          channels=channels),
                  inertia_offset_b=inertia_b, reference_area=area,
                  reference_chord=sm.wing.mac_length, reference_span=sm.wing.span,
                  mass_names=("yasim",), surface_names=surface_names(model),
                  propellers=pr.propellers, engines=pr.engines, jets=pr.jets,
                  thrusters=pr.thrusters, propeller_names=pr.propeller_names,
                  jet_names=pr.jet_names, thruster_names=pr.thruster_names)
    return ac


def _surface_stack(fields: dict) -> Surface:
    """A stacked :class:`~flightjax.Surface` (with YASim's terms) from arrays with a leading
    ``(n,)`` axis, validated where concrete (each surface, by the constructor's checks)."""
    concrete = all(is_concrete(x) for x in jax.tree.leaves(fields))
    template = Surface(np.zeros(3), np.eye(3), c0=1.0, flap_lift=0.1)  # extended = True
    names = [f.name for f in dataclasses.fields(Surface)
             if f.name not in STATIC_FIELDS]
    # flightjax's slipstreams and rate factor (docs/model.md, sections 3.10 and 3.12) are
    # not YASim's: 0 and 1, not evaluated
    fields = {"slipstream": jnp.zeros_like(jnp.asarray(fields["c0"])),
              "control_slipstream": jnp.zeros_like(jnp.asarray(fields["c0"])),
              "rate_factor": jnp.ones_like(jnp.asarray(fields["c0"])), **fields}
    leaves = [jnp.asarray(fields[n]) for n in names]
    stack = jax.tree.unflatten(jax.tree.structure(template), leaves)
    if concrete:
        n = int(np.shape(fields["c0"])[0])
        for i in range(n):  # the constructor's checks, surface by surface
            Surface(**{k: np.asarray(v)[i] for k, v in fields.items()}, extended=True,
                    name=f"surface[{i}]")
    return stack


@dataclasses.dataclass(frozen=True)
class YasimAircraft:
    """A loaded YASim aircraft (:func:`load`).

    - `aircraft`: the flightjax :class:`~flightjax.Aircraft` (fly, trim, fit, sweep it).
    - `solution`: the solver's results it was built with (:class:`Solution`).
    - `model`: the parsed file; `configuration`: its mass state and held controls.
    - `solve_result`: flightjax's solver's answer
      (:class:`~flightjax.yasim.SolveResult`: residuals, iterations, the two runs), or
      None where the solution was given.
    """

    aircraft: Aircraft
    solution: Solution
    model: YasimModel
    configuration: str
    solve_result: Any = None

    def as_config(self, name: str = "yasim-aircraft"):
        """The aircraft as a :class:`flightjax.AircraftConfig` whose design cruise point is
        the file's cruise configuration (speed, altitude): what the CLI flies and
        :func:`flightjax.save_aircraft` writes (the TOML form of every YASim term;
        docs/config-reference.md)."""
        from .._io.config import AircraftConfig

        cruise = self.model.numbers.cruise
        return AircraftConfig(aircraft=self.aircraft, name=name,
                              cruise_speed=float(np.asarray(cruise["speed"])),
                              cruise_altitude=float(np.asarray(cruise["alt"])),
                              stall_alpha=None, description={})


class SolveError(InputError):
    """YASim's solver finds no acceptable solution for a file (the message names YASim's
    failure and the unmet condition); `result` holds the answer it stopped at."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


def load(path: str | os.PathLike, *, solution: Solution | str | None = None,
         configuration: str = "approach", rpm_reading: str = "engine") -> YasimAircraft:
    """Read a YASim aircraft file, solve it as YASim does and build the aircraft YASim
    flies (docs/yasim.md).

    **Arguments:**

    - `path`: the ``.xml`` file (read safely: :func:`flightjax.yasim.parse`).
    - `solution`: None (the default): :func:`flightjax.yasim.solve` finds it from the
      file's cruise and approach figures; or the five numbers (:class:`Solution`, or its
      ``key=value`` text: :meth:`Solution.parse`), e.g. what ``yasim -test`` printed.
    - `configuration`: ``"approach"``, ``"cruise"`` or ``"empty"`` (masses, held
      controls).
    - `rpm_reading`: the solver's reading of a governed propeller's min-rpm/max-rpm
      (``"engine"``: YASim 2020.3's; ``"propeller"``: its in-flight governor's;
      docs/yasim.md 14.3).

    Raises :class:`flightjax.InputError` naming the file, the line, the element and the
    attribute of any problem in the file, and :class:`SolveError` (an InputError) where the
    solver finds no acceptable solution. A geared constant-speed propeller under the
    ``"engine"`` reading is a :class:`~flightjax.yasim.YasimWarning`.
    """
    import warnings

    from ._solver import diagnose, failure, rpm_reading_notes, solve, yasim_path
    from ._xml import YasimWarning

    model = parse(path)
    result = None
    if solution is None:
        result = solve(model, rpm_reading=rpm_reading)
        message = failure(model, result)
        if message is not None:
            lines = diagnose(model, result, rpm_reading=rpm_reading)
            path_result = yasim_path(model, rpm_reading=rpm_reading)
            if path_result.message is not None:
                lines.append(f"YASim's own iteration stops after {path_result.iterations} "
                             f"iteration(s): {path_result.message}")
            raise SolveError(
                f"{os.fspath(path)}: YASim's solver: {message}\n  " + "\n  ".join(lines)
                + "\n  (give solution=... to build the aircraft with other numbers)", result)
        solution = result.solution
        if rpm_reading == "engine":
            for note in rpm_reading_notes(model):
                warnings.warn(f"{os.path.basename(os.fspath(path))}: {note}", YasimWarning,
                              stacklevel=2)
    elif isinstance(solution, str):
        solution = Solution.parse(solution)
    return YasimAircraft(aircraft=build(model, solution, configuration), solution=solution,
                         model=model, configuration=configuration, solve_result=result)
