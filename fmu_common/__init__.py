"""What both FMUs agree on, and the FMI infrastructure both slaves use.

- :mod:`fmu_common.parameters`: the plate parameters (the plant's and the controller's
  design model) and their validation;
- :mod:`fmu_common.contract`: the build-time sizes (stations, field rows), the station
  and field grids, and the names, descriptions and units of every exchanged variable;
- :mod:`fmu_common.fmi_guard` and :mod:`fmu_common.state_bytes`: the host-facing guard
  of the pythonfmu slaves and the plain-array FMU state format;
- :mod:`fmu_common.host_steps`: host step sizes compared up to the rounding of the
  host's time arithmetic (``docs/hosts.md``).

Both FMUs bundle this package (``build_fmus.py``); importing it does not import pythonfmu
(only :mod:`fmu_common.fmi_guard` does).
"""
from .parameters import ParameterError, PhysicalPlate, PlateParameters, check_mode

__all__ = ["PlateParameters", "PhysicalPlate", "ParameterError", "check_mode"]
