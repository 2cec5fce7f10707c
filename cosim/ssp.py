"""The plate and its controller as an SSP 1.0 system (``.ssp``).

Usage::

    python -m cosim.ssp OUT.ssp [--fmu-dir DIR] [--set ELEMENT.NAME=VALUE ...]
                                [--stop 10] [--step 0.001] [--all-outputs]

writes ``OUT.ssp``, a zip with

- ``SystemStructure.ssd``: one system ``PlateFlutterLoop`` with the components
  ``ElasticPlate`` (``resources/ElasticPlate.fmu``) and ``PlateController``
  (``resources/PlateController.fmu``), in that order; a connector for every input,
  for every output that feeds an input and for the energies (``--all-outputs``:
  every output); one connection per input, from the output of the same name in the
  other FMU (666 at Ns = 37: 3 load and 15 measurement families); the paper's parameter set as an inline parameter set
  bound to the system, with hierarchical names (``ElasticPlate.theta``); and a
  default experiment (0 to ``--stop``) whose annotation gives the fixed
  communication step and the ordering the project's master uses;
- ``resources/ElasticPlate.fmu`` and ``resources/PlateController.fmu``.

The FMUs are taken from ``--fmu-dir`` when both are there, else built into it with
:func:`fmu_build.build` (default folder: ``dist/``, built or brought up to date).

The parameter set (:func:`paper_parameter_set`) holds every parameter of both
FMUs: the paper's simulation set (docs/model.md, section 2.1: eps = 3, mu1 = 1.8, mu2 = 0.2,
a = 0.2, theta = 0.057, xi = 0.2, L = 9, N = 3, delta_i = 5, L_i = 5, the paper's
initial state, time step 0.001) and, for the numerical resolution the paper does
not fix, the FMU's own start value, so that the file alone defines the run.

Running it with fmpy
--------------------
:func:`simulate_with_fmpy` runs the package with ``fmpy.ssp.simulate_ssp`` (fmpy
0.3.32) and undoes what that runner does differently from an SSP-conforming
importer:

- it does not apply the SSD's parameter bindings (it parses them, but only uses
  its ``parameter_set`` argument), so the SSD's set is passed explicitly; it sets a
  Boolean from the string ``"false"`` to true (``value != 0.0``), so Boolean
  values are passed as Python bools;
- its loop is ``while time < stop_time: time += step_size``, which with a step of
  0.001 takes one step too many (10001 to t = 10); the stop time passed is half a
  step short;
- it steps every component from the values exchanged at the start of the step
  (Jacobi ordering; the project's master uses Gauss-Seidel, plant first, by
  default), starts every input at 0 without an exchange after initialization,
  records nothing at the start time and labels each row with the time at the
  start of the step although it holds the outputs at its end; the rows returned
  here are labelled with the end of the step;
- it exchanges each connector with its own ``fmi2GetReal``/``fmi2SetReal`` call
  (about 900 calls a step here, against 4 in the master) and reads the energy
  outputs at every step (``benchmarks/endurance.py --only ssp`` measures the time).

Compare its results with the master run with ``ordering="jacobi"``. The closed loop
is sensitive to the one-step delay between the orderings: at t = 10 s the plant
energy of the Jacobi and the Gauss-Seidel runs differ by far more than 1 %
(``benchmarks/endurance.py --only ssp`` measures both).
"""
from __future__ import annotations

import argparse
import math
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence
from xml.etree import ElementTree as ET

import numpy as np

__all__ = [
    "CONTROLLER",
    "PLANT",
    "SSP_STEP_ANNOTATION",
    "SspError",
    "SspSystem",
    "connections",
    "paper_parameter_set",
    "read_ssp_system",
    "simulate_with_fmpy",
    "write_ssp",
    "main",
]

#: Component names in the SSD: the model identifiers of the two FMUs.
PLANT = "ElasticPlate"
CONTROLLER = "PlateController"
#: Annotation type on ``DefaultExperiment`` that carries the communication step.
SSP_STEP_ANNOTATION = "org.plate-flutter-fmu.fixed-step-master"
#: Outputs given a connector although nothing is connected to them (to be recorded).
RECORDED_OUTPUTS: tuple[str, ...] = ("energy", "energy_physical", "energy_hat")

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "pf": "urn:plate-flutter-fmu:ssp-annotation",
}
for _prefix, _uri in _NS.items():
    ET.register_namespace(_prefix, _uri)

#: The paper's simulation set (docs/model.md, section 2.1), per FMU. The model parameters are
#: the defaults of :class:`fmu_common.parameters.PlateParameters`, which are the paper's.
_PAPER_DESIGN: dict[str, Any] = {"N": 3, "delta1": 5.0, "delta2": 5.0, "delta3": 5.0,
                                 "l1": 5.0, "l2": 5.0, "l3": 5.0, "control_enabled": True}
_PAPER_PLANT_NUMERICS: dict[str, Any] = {"ic_scale": 1.0, "dt_max": 1e-3, "damping": 0.0}
_MODEL_PARAMETERS = ("eps", "mu1", "mu2", "a", "theta", "xi", "L")


class SspError(ValueError):
    """The SSP cannot be written or read as asked (names, values, FMUs)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{_NS[prefix]}}}{tag}"


# =========================================================================== model descriptions
def _md(fmu: str | Path):
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise SspError(f"{fmu} is not an FMI 2.0 co-simulation FMU")
    return md


def connections(plant_md, controller_md) -> list[tuple[str, str, str]]:
    """Connections by name: ``(start_element, end_element, name)`` for every input.

    Parameters
    ----------
    plant_md, controller_md : fmpy.model_description.ModelDescription
        The two FMUs' model descriptions; their components are named by
        :data:`PLANT` and :data:`CONTROLLER`.

    Returns
    -------
    list of tuple
        The plant's inputs first, each fed by the controller output of the same
        name, then the controller's inputs, in model-description order.

    Raises
    ------
    SspError
        When an input has no output of the same name and type in the other FMU.
    """
    mds = {PLANT: plant_md, CONTROLLER: controller_md}
    out, problems = [], []
    for dst, src in ((PLANT, CONTROLLER), (CONTROLLER, PLANT)):
        outputs = {v.name: v for v in mds[src].modelVariables if v.causality == "output"}
        for v in mds[dst].modelVariables:
            if v.causality != "input":
                continue
            s = outputs.get(v.name)
            if s is None:
                problems.append(f"{dst}.{v.name} has no output {v.name} in {src}")
            elif s.type != v.type:
                problems.append(f"{dst}.{v.name} is {v.type} but {src}.{v.name} is {s.type}")
            else:
                out.append((src, dst, v.name))
    if problems:
        shown = problems[:5] + ([f"... {len(problems) - 5} more"] if len(problems) > 5 else [])
        raise SspError("the FMUs do not connect by name: " + "; ".join(shown))
    return out


def _parse(var, value: Any) -> Any:
    """``value`` as the Python value of the variable's FMI type (bool, int, float)."""
    try:
        if var.type == "Real":
            v = float(value)
            if not math.isfinite(v):
                raise ValueError
            return v
        if var.type in ("Integer", "Enumeration"):
            if isinstance(value, str):
                return int(value.strip())
            if isinstance(value, (bool, np.bool_)) or float(value) != int(value):
                raise ValueError
            return int(value)
        if var.type == "Boolean":
            if isinstance(value, str):
                low = value.strip().lower()
                if low not in ("true", "false", "1", "0"):
                    raise ValueError
                return low in ("true", "1")
            if isinstance(value, (bool, np.bool_)) or value in (0, 1):
                return bool(value)
            raise ValueError
    except (TypeError, ValueError):
        pass
    raise SspError(f"{value!r} is not a valid (finite) {var.type} value for {var.name}")


def paper_parameter_set(plant_md, controller_md,
                        overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The paper's parameter set for both FMUs, by hierarchical name.

    Parameters
    ----------
    plant_md, controller_md : fmpy.model_description.ModelDescription
        The two FMUs' model descriptions.
    overrides : mapping, optional
        ``"ElasticPlate.NAME"`` or ``"PlateController.NAME"`` to value (strings are
        parsed by the variable's type), applied last.

    Returns
    -------
    dict
        ``"Element.name"`` to a Python value (float, int or bool) for every
        parameter of both FMUs, plant first, in model-description order: the
        paper's values where the paper fixes them, the FMU's start value otherwise.

    Raises
    ------
    SspError
        For an override that names no parameter of either FMU, or an invalid value.
    """
    from fmu_common.parameters import PlateParameters

    paper = PlateParameters()
    model = {name: float(getattr(paper, name)) for name in _MODEL_PARAMETERS}
    wanted = {PLANT: {**model, **_PAPER_PLANT_NUMERICS}, CONTROLLER: {**model, **_PAPER_DESIGN}}
    values: dict[str, Any] = {}
    params: dict[str, Any] = {}
    for element, md in ((PLANT, plant_md), (CONTROLLER, controller_md)):
        for v in md.modelVariables:
            if v.causality != "parameter":
                continue
            key = f"{element}.{v.name}"
            params[key] = v
            if v.name in wanted[element]:
                values[key] = _parse(v, wanted[element][v.name])
            elif v.start is not None:
                values[key] = _parse(v, v.start)
    missing = [f"{e}.{n}" for e, names in wanted.items() for n in names if f"{e}.{n}" not in params]
    if missing:
        raise SspError(f"the FMUs lack parameters of the paper's set: {', '.join(missing)}")
    for key, value in (overrides or {}).items():
        if key not in params:
            import difflib

            close = difflib.get_close_matches(key, list(params), n=3)
            raise SspError(f"{key!r} is not a parameter of {PLANT} or {CONTROLLER}"
                           + (f" (close: {', '.join(close)})" if close else "")
                           + "; use ELEMENT.NAME")
        values[key] = _parse(params[key], value)
    return values


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))  # shortest repr that round-trips


# =========================================================================== writing
def _ssd(plant_md, controller_md, params: Mapping[str, Any], stop: float, step: float,
         all_outputs: bool) -> bytes:
    links = connections(plant_md, controller_md)
    fed = {(src, name) for src, _, name in links}
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": "PlateFlutterLoop",
                       "description": "2-D elastic plate in supersonic flow (Huang & Wang) with the "
                                      "observer-based boundary controller, connected by name",
                       "generationTool": "cosim.ssp (plate-flutter-fmu)"})
    system = ET.SubElement(root, _q("ssd", "System"),
                           {"name": "PlateFlutterLoop",
                            "description": "plant outputs (free edge x = 0) feed the controller; "
                                           "controller outputs U1, U2, U3 are the plant's loads at x = 1"})
    # TElement: Connectors, ElementGeometry, ParameterBindings; TSystem then Elements, Connections
    bindings = ET.SubElement(system, _q("ssd", "ParameterBindings"))
    binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"),
                            {"description": "the paper's simulation set (hierarchical names)"})
    pvalues = ET.SubElement(binding, _q("ssd", "ParameterValues"))
    pset = ET.SubElement(pvalues, _q("ssv", "ParameterSet"), {"version": "1.0", "name": "paper"})
    plist = ET.SubElement(pset, _q("ssv", "Parameters"))
    types = {f"{e}.{v.name}": v.type for e, md in ((PLANT, plant_md), (CONTROLLER, controller_md))
             for v in md.modelVariables}
    for key, value in params.items():
        p = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": key})
        ET.SubElement(p, _q("ssv", types[key]), {"value": _value_text(value)})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for element, md in ((PLANT, plant_md), (CONTROLLER, controller_md)):
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": element, "type": "application/x-fmu-sharedlibrary",
                              "source": f"resources/{element}.fmu", "implementation": "CoSimulation",
                              "description": (md.description or "")[:300]})
        conns = ET.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            keep = v.causality == "input" or (v.causality == "output" and (
                all_outputs or (element, v.name) in fed or v.name in RECORDED_OUTPUTS))
            if not keep:
                continue
            attrs = {"name": v.name, "kind": v.causality}
            if v.description:
                attrs["description"] = v.description
            c = ET.SubElement(conns, _q("ssd", "Connector"), attrs)
            ET.SubElement(c, _q("ssc", "Real" if v.type == "Real" else v.type))
    conn_el = ET.SubElement(system, _q("ssd", "Connections"))
    for src, dst, name in links:
        ET.SubElement(conn_el, _q("ssd", "Connection"),
                      {"startElement": src, "startConnector": name, "endElement": dst,
                       "endConnector": name})
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0", "stopTime": repr(float(stop))})
    ann = ET.SubElement(ET.SubElement(exp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        {"type": SSP_STEP_ANNOTATION})
    ET.SubElement(ann, _q("pf", "FixedStepMaster"),
                  {"stepSize": repr(float(step)), "ordering": "gauss-seidel",
                   "orderingDescription": f"{PLANT} steps first; {CONTROLLER} then reads the plant "
                                          "outputs at the end of the step"})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(out: str | Path, plant_fmu: str | Path, controller_fmu: str | Path,
              parameters: Mapping[str, Any] | None = None, stop: float = 10.0, step: float = 1e-3,
              all_outputs: bool = False) -> Path:
    """Write the SSP package of the closed loop.

    Parameters
    ----------
    out : str or pathlib.Path
        The ``.ssp`` file to write (its folder is created).
    plant_fmu, controller_fmu : str or pathlib.Path
        ``ElasticPlate.fmu`` and ``PlateController.fmu``, built with the same
        number of stations.
    parameters : mapping, optional
        Overrides of the paper's set, ``"Element.NAME"`` to value
        (see :func:`paper_parameter_set`).
    stop, step : float
        Default experiment: stop time and fixed communication step, s
        (``stop`` must be a positive whole number of steps).
    all_outputs : bool
        Give every output a connector (default: inputs, connected outputs and
        :data:`RECORDED_OUTPUTS`).

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    SspError
        When the FMUs are not the project's pair or do not connect by name, a
        parameter is unknown or invalid, or ``stop``/``step`` are not positive
        with ``stop`` a whole number of steps.
    """
    if not (math.isfinite(step) and step > 0 and math.isfinite(stop) and stop > 0):
        raise SspError(f"stop = {stop!r} and step = {step!r} must be positive numbers")
    n = round(stop / step)
    if n < 1 or abs(n * step - stop) > 1e-9 * stop:
        raise SspError(f"stop = {stop!r} must be a whole number of steps of {step!r}")
    plant_md, controller_md = _md(plant_fmu), _md(controller_fmu)
    for label, md, want in (("plant", plant_md, PLANT), ("controller", controller_md, CONTROLLER)):
        if md.coSimulation.modelIdentifier != want:
            raise SspError(f"the {label} FMU is {md.coSimulation.modelIdentifier}, expected {want}")
    params = paper_parameter_set(plant_md, controller_md, parameters)
    ssd = _ssd(plant_md, controller_md, params, stop, step, all_outputs)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(tmp, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd, compress_type=zipfile.ZIP_DEFLATED)
        # FMUs are zips already: store them
        zf.write(plant_fmu, f"resources/{PLANT}.fmu", compress_type=zipfile.ZIP_STORED)
        zf.write(controller_fmu, f"resources/{CONTROLLER}.fmu", compress_type=zipfile.ZIP_STORED)
    tmp.replace(out)
    return out


# =========================================================================== reading
@dataclass(frozen=True)
class SspSystem:
    """What :func:`read_ssp_system` found in an ``.ssp`` (through fmpy's reader).

    Attributes
    ----------
    parameters : dict
        Hierarchical name to Python value (bool, int, float) of the system's bindings.
    connections : list of tuple
        ``(start_element, start_connector, end_element, end_connector)``.
    components : list of str
        Component names in the SSD's order.
    stop, step : float or None
        Default experiment stop time and the annotated communication step.
    """

    parameters: dict
    connections: list
    components: list
    stop: float | None
    step: float | None


def read_ssp_system(ssp: str | Path) -> SspSystem:
    """Read an ``.ssp`` written by :func:`write_ssp` with fmpy's SSD reader (schema-validated).

    Parameters
    ----------
    ssp : str or pathlib.Path
        The package.

    Returns
    -------
    SspSystem
    """
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema
    system = ssd.system
    types: dict[str, str] = {}
    params: dict[str, Any] = {}
    for binding in system.parameterBindings:
        for pset in binding.parameterValues:
            for p in pset.parameters:
                types[p.name] = p.type
                if p.type == "Boolean":
                    params[p.name] = p.value.strip().lower() in ("true", "1")
                elif p.type == "Integer":
                    params[p.name] = int(p.value)
                else:
                    params[p.name] = float(p.value)
    links = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections]
    # fmpy does not read DefaultExperiment: take stop and step from the XML
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    stop = step = None
    exp = root.find("ssd:DefaultExperiment", _NS)
    if exp is not None:
        stop = float(exp.get("stopTime")) if exp.get("stopTime") else None
        for ann in exp.findall("ssd:Annotations/ssc:Annotation", _NS):
            if ann.get("type") == SSP_STEP_ANNOTATION:
                m = ann.find("pf:FixedStepMaster", _NS)
                if m is not None and m.get("stepSize"):
                    step = float(m.get("stepSize"))
    return SspSystem(parameters=params, connections=links,
                     components=[e.name for e in system.elements], stop=stop, step=step)


def simulate_with_fmpy(ssp: str | Path, stop: float | None = None,
                       step: float | None = None) -> dict[str, np.ndarray]:
    """Run an ``.ssp`` with ``fmpy.ssp.simulate_ssp`` and the SSD's own parameter set.

    See the module documentation for what fmpy's runner does and what is undone
    here (parameters passed explicitly, Booleans as bools, stop time half a step
    short so that exactly ``stop/step`` steps are taken, rows relabelled).

    Parameters
    ----------
    ssp : str or pathlib.Path
        The package.
    stop, step : float, optional
        Default: the SSD's default experiment and annotated step.

    Returns
    -------
    dict of str to numpy.ndarray
        ``"time"`` (end of each step: ``h, 2h, ..., stop``; fmpy records nothing at
        the start time) and one column per connector path (``"ElasticPlate.energy"``).
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    info = read_ssp_system(ssp)
    stop = info.stop if stop is None else float(stop)
    step = info.step if step is None else float(step)
    if stop is None or step is None:
        raise SspError(f"{ssp}: give stop and step (the SSD has no default experiment for them)")
    n = round(stop / step)
    if n < 1 or abs(n * step - stop) > 1e-9 * stop:
        raise SspError(f"stop = {stop!r} must be a whole number of steps of {step!r}")
    pset = ParameterSet(name="paper")
    for name, value in info.parameters.items():
        # Python values: fmpy's set_value turns any string, "false" too, into a true Boolean
        pset.parameters.append(Parameter(name=name, value=value))
    rows = simulate_ssp(str(ssp), start_time=0.0, stop_time=stop - 0.5 * step, step_size=step,
                        parameter_set=pset)
    if len(rows) != n:
        raise SspError(f"fmpy took {len(rows)} steps instead of {n}")
    out = {"time": (np.arange(n) + 1) * step}
    for name in rows.dtype.names[1:]:
        out[name] = np.asarray(rows[name], dtype=float)
    return out


# =========================================================================== command line
def _fmus(fmu_dir: Path | None) -> tuple[Path, Path]:
    import fmu_build

    folder = Path(fmu_dir) if fmu_dir is not None else fmu_build.DEFAULT_OUT
    paths = (folder / f"{PLANT}.fmu", folder / f"{CONTROLLER}.fmu")
    if fmu_dir is None or not all(p.is_file() for p in paths):
        built = fmu_build.build(folder, quiet=True)
        paths = (Path(built[PLANT]), Path(built[CONTROLLER]))
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m cosim.ssp",
        description="Write the closed loop (ElasticPlate + PlateController, connected by name, the "
                    "paper's parameter set) as an SSP 1.0 package.")
    parser.add_argument("out", help="the .ssp file to write")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="folder with ElasticPlate.fmu and PlateController.fmu (built there if "
                             "missing; default: dist/, built or brought up to date)")
    parser.add_argument("--set", action="append", default=[], metavar="ELEMENT.NAME=VALUE",
                        help="override a parameter, e.g. ElasticPlate.theta=0.1 (repeatable)")
    parser.add_argument("--stop", type=float, default=10.0, help="default experiment stop time, s (10)")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step, s (0.001)")
    parser.add_argument("--all-outputs", action="store_true", help="a connector for every output")
    args = parser.parse_args(argv)
    if Path(args.out).suffix != ".ssp":
        parser.error(f"{args.out}: the file name must end in .ssp")
    overrides = {}
    for item in args.set:
        key, eq, value = item.partition("=")
        if not eq or "." not in key:
            parser.error(f"--set {item!r}: use ELEMENT.NAME=VALUE")
        overrides[key] = value
    try:
        plant, ctrl = _fmus(args.fmu_dir)
        path = write_ssp(args.out, plant, ctrl, parameters=overrides, stop=args.stop, step=args.step,
                         all_outputs=args.all_outputs)
        info = read_ssp_system(path)
    except Exception as exc:  # noqa: BLE001 - report any failure as one line
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path}: {len(info.components)} components, {len(info.connections)} connections, "
          f"{len(info.parameters)} parameter values, stop {info.stop:g} s, step {info.step:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
