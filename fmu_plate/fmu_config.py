"""Build-time configuration shared by both FMU slaves.

FMI 2 has no arrays and no structural parameters, so the number of stations
along the edge (``Ns``) and of field-output rows in x (``Nxf``) are fixed when
an FMU is built. ``build_fmus.py`` writes them to ``build_config.json`` next
to the slave script inside the FMU's ``resources/`` folder; the slave reads it
when its module is imported. Without the file (a slave imported from the source
tree, as the unit tests do) the defaults apply.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["BuildConfig", "CONFIG_NAME", "EDGE_MEASUREMENTS", "ACTUATED_EDGE_MEASUREMENTS", "load_build_config", "station_grid", "field_x_grid"]

CONFIG_NAME = "build_config.json"

#: The nine free-edge measurements, in this order: the plant's outputs and the
#: controller's inputs ``<name>[j]`` (the interface contract between the FMUs).
EDGE_MEASUREMENTS = ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x")

#: The six measurements at the actuated edge x = 1, in this order: the plant's
#: outputs and the controller's inputs ``<name>[j]`` (used by the collocated
#: controller, ``docs/collocated.md``).
ACTUATED_EDGE_MEASUREMENTS = ("act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")


@dataclass(frozen=True)
class BuildConfig:
    """Sizes fixed at build time.

    Parameters
    ----------
    stations : int
        ``Ns``, the number of stations ``y_j = (j-1) L/(Ns-1)``, j = 1..Ns, on
        the free edge (measurements) and on the actuated edge (inputs).
    field_rows : int
        ``Nxf``, the number of x positions ``x_i = (i-1)/(Nxf-1)`` of the
        field outputs used for figures (plant fields, controller estimates).
    """

    stations: int = 37
    field_rows: int = 5

    def __post_init__(self) -> None:
        if isinstance(self.stations, bool) or int(self.stations) != self.stations or self.stations < 3:
            raise ValueError(f"stations = {self.stations!r} must be an integer >= 3")
        if isinstance(self.field_rows, bool) or int(self.field_rows) != self.field_rows or self.field_rows < 2:
            raise ValueError(f"field_rows = {self.field_rows!r} must be an integer >= 2")
        object.__setattr__(self, "stations", int(self.stations))
        object.__setattr__(self, "field_rows", int(self.field_rows))

    def write(self, folder: str | Path) -> Path:
        path = Path(folder) / CONFIG_NAME
        path.write_text(json.dumps(asdict(self), indent=1))
        return path


def load_build_config(slave_file: str | Path) -> BuildConfig:
    """The configuration written beside ``slave_file``, or the defaults."""
    path = Path(slave_file).with_name(CONFIG_NAME)
    if path.is_file():
        return BuildConfig(**json.loads(path.read_text()))
    return BuildConfig()


def station_grid(stations: int, L: float) -> np.ndarray:
    """Station coordinates ``y_j = (j-1) L/(Ns-1)``, j = 1..Ns."""
    return np.linspace(0.0, L, stations)


def field_x_grid(field_rows: int) -> np.ndarray:
    """Field-output x positions ``x_i = (i-1)/(Nxf-1)``, i = 1..Nxf."""
    return np.linspace(0.0, 1.0, field_rows)
