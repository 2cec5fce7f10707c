"""The contract between the two FMUs: build-time sizes, grids and the exchanged variables.

Both slaves (``fmu_plate.elastic_plate_fmu``, ``fmu_controller.plate_controller_fmu``)
generate their exchanged variables from :data:`EXCHANGED` and their plate parameters'
descriptions from :data:`PLATE_PARAMETER_DOC`, so the two sides of a connection carry
the same name, description and unit; the README's interface tables are generated from
the built FMUs (``python -m cosim.describe``).

Build-time configuration:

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

__all__ = ["BuildConfig", "CONFIG_NAME", "EDGE_MEASUREMENTS", "ACTUATED_EDGE_MEASUREMENTS", "LOADS", "Exchanged",
           "EXCHANGED", "PLATE_PARAMETER_DOC", "load_build_config", "field_x_grid"]

CONFIG_NAME = "build_config.json"

#: The nine free-edge measurements, in this order: the plant's outputs and the
#: controller's inputs ``<name>[j]`` (the interface contract between the FMUs).
EDGE_MEASUREMENTS = ("w", "w_t", "w_x", "alpha", "alpha_t", "alpha_x", "beta", "beta_t", "beta_x")

#: The six measurements at the actuated edge x = 1, in this order: the plant's
#: outputs and the controller's inputs ``<name>[j]`` (used by the collocated
#: controller, ``docs/collocated.md``).
ACTUATED_EDGE_MEASUREMENTS = ("act_w", "act_w_t", "act_alpha", "act_alpha_t", "act_beta", "act_beta_t")

#: The boundary loads at (1, y_j): the controller's outputs and the plant's inputs ``<name>[j]``.
LOADS = ("U1", "U2", "U3")


@dataclass(frozen=True)
class Exchanged:
    """One exchanged family ``<name>[j]``, j = 1..Ns.

    Parameters
    ----------
    quantity : str
        What it is and where.
    unit : str
        Its unit (the model is dimensionless; the unit says in what it is measured).
    note : str
        Who reads it, where that matters (the controller's two designs).
    """

    quantity: str
    unit: str
    note: str = ""

    def description(self, j: int, stations: int) -> str:
        """The FMI description of station ``j`` (1-based) of ``stations``."""
        note = f"; {self.note}" if self.note else ""
        return f"{self.quantity} [{self.unit}]{note}; station j = {j} of {stations}, y_j = (j-1) L/{stations - 1}"


_COLLOCATED = "read by the collocated design (docs/collocated.md)"
_NO_DESIGN = "read by no design (it completes the edge state)"
#: Every exchanged family: the nine free-edge measurements, the six actuated-edge ones, the loads.
EXCHANGED: dict[str, Exchanged] = {
    "w": Exchanged("deflection w at the free edge (0, y_j)", "dimensionless, length/chord"),
    "w_t": Exchanged("deflection rate w_t at (0, y_j)", "1/s"),
    "w_x": Exchanged("slope w_x at (0, y_j), = alpha by the free-edge condition", "dimensionless"),
    "alpha": Exchanged("rotation alpha at (0, y_j)", "rad"),
    "alpha_t": Exchanged("rotation rate alpha_t at (0, y_j)", "rad/s"),
    "alpha_x": Exchanged("alpha_x at (0, y_j), = 0 by the free-edge condition", "rad per chord"),
    "beta": Exchanged("rotation beta at (0, y_j)", "rad"),
    "beta_t": Exchanged("rotation rate beta_t at (0, y_j)", "rad/s"),
    "beta_x": Exchanged("beta_x at (0, y_j), = -alpha_y by the free-edge condition", "rad per chord"),
    "act_w": Exchanged("deflection w at the actuated edge (1, y_j)", "dimensionless, length/chord", _NO_DESIGN),
    "act_w_t": Exchanged("deflection rate w_t at the actuated edge (1, y_j)", "1/s", _COLLOCATED),
    "act_alpha": Exchanged("rotation alpha at the actuated edge (1, y_j)", "rad", _COLLOCATED),
    "act_alpha_t": Exchanged("rotation rate alpha_t at the actuated edge (1, y_j)", "rad/s", _COLLOCATED),
    "act_beta": Exchanged("rotation beta at the actuated edge (1, y_j)", "rad", _NO_DESIGN),
    "act_beta_t": Exchanged("rotation rate beta_t at the actuated edge (1, y_j)", "rad/s", _COLLOCATED),
    "U1": Exchanged("shear force U1 at the actuated edge (1, y_j); w_x = alpha + U1 eps/a there",
                    "dimensionless, scaled by E*I*/L1*^2"),
    "U2": Exchanged("bending moment U2 at (1, y_j); alpha_x = U2 there", "dimensionless, scaled by E*I*/L1*"),
    "U3": Exchanged("twisting moment U3 at (1, y_j); beta_x = -alpha_y + U3 there",
                    "dimensionless, scaled by E*I*/L1*"),
}
assert tuple(EXCHANGED) == EDGE_MEASUREMENTS + ACTUATED_EDGE_MEASUREMENTS + LOADS

#: The plate parameters (:class:`fmu_common.parameters.PlateParameters`), described once for both FMUs.
PLATE_PARAMETER_DOC: dict[str, str] = {
    "eps": "translational inertia over shear stiffness rho h/(k'Gh); transverse wave speed 1/sqrt(eps) "
           "[dimensionless]",
    "mu1": "rotary inertia rho I1 of alpha; wave speed 1/sqrt(mu1) [dimensionless]",
    "mu2": "rotary inertia rho I2 of beta; wave speed 1/sqrt(mu2) [dimensionless]",
    "a": "mass per area rho h; a/eps = k'Gh is the shear stiffness [dimensionless]",
    "theta": "piston-theory anti-damping coefficient rho_f U/(M k'Gh), >= 0 [dimensionless]",
    "xi": "piston-theory stiffness coefficient rho_f U^2/(M k'Gh), >= 0 [dimensionless]",
    "L": "span over chord; the plate is (0,1) x (0,L) [dimensionless]",
}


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


def field_x_grid(field_rows: int) -> np.ndarray:
    """Field-output x positions ``x_i = (i-1)/(Nxf-1)``, i = 1..Nxf."""
    return np.linspace(0.0, 1.0, field_rows)
