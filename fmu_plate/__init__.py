"""The 2-D elastic plate plant: parameters, discretization and the ElasticPlate FMU.

Importing this package is cheap and does not import pythonfmu; the FMU slave
lives in :mod:`fmu_plate.elastic_plate_fmu`.
"""
from .parameters import ParameterError, PhysicalPlate, PlateParameters, check_mode

__all__ = ["PlateParameters", "PhysicalPlate", "ParameterError", "check_mode"]
