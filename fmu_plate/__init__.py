"""The 2-D elastic plate plant: discretization, initial states and the ElasticPlate FMU.

Importing this package is cheap and does not import pythonfmu; the FMU slave
lives in :mod:`fmu_plate.elastic_plate_fmu`. The plate parameters are defined in
:mod:`fmu_common.parameters` (shared with the controller) and re-exported here.
"""
from fmu_common.parameters import ParameterError, PhysicalPlate, PlateParameters, check_mode

__all__ = ["PlateParameters", "PhysicalPlate", "ParameterError", "check_mode"]
