"""OpenSim files: models (``.osim``), Storage tables (``.sto``/``.mot``), ControlSets.

Only NumPy and the standard library are needed; OpenSim itself is not.

* :func:`read_osim` -> :class:`OsimModel`: Thelen 2003 muscle parameters.
* :func:`read_sto` -> :class:`StoTable`, :func:`write_sto`: time series.
* :func:`read_controls` -> ``{name: Signal}``, :func:`controls_for`: excitations.
* :func:`load_trial` -> :class:`Trial`: a model's muscles with their inputs,
  aligned by name; ``trial.simulate()``.
* ``thelen.io.results``: a SimulationResult as columns, pandas, xarray, and
  ``.sto``/``.csv``/``.parquet`` files; ``thelen.io.frames``: DataFrames and
  DataArrays as tables (pandas and xarray are optional).
* :func:`equilibrium_table` -> :class:`EquilibriumTable`: each muscle's equilibrium
  fiber length for a muscle-tendon length or a table of them (``thelen equilibrium``).
* :func:`mtu_lengths` -> :class:`MtuLengths`: muscle-tendon lengths and speeds from
  joint kinematics, computed by OpenSim itself (needs the ``opensim`` extra).
"""

from __future__ import annotations

from .controls import control_name, controls_for, read_controls
from .equilibrium import EquilibriumTable, equilibrium_table
from .osim import NEW_DEFAULTS, THELEN_TAGS, OsimModel, opensim_era, read_osim
from .mtu import MtuLengths, mtu_lengths
from .sto import StoTable, read_sto, write_sto
from .trial import Trial, load_trial

__all__ = [
    "read_osim",
    "OsimModel",
    "opensim_era",
    "THELEN_TAGS",
    "NEW_DEFAULTS",
    "read_sto",
    "write_sto",
    "StoTable",
    "read_controls",
    "controls_for",
    "control_name",
    "load_trial",
    "Trial",
    "mtu_lengths",
    "MtuLengths",
    "equilibrium_table",
    "EquilibriumTable",
]
