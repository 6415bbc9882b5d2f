"""Type stubs of ``thelen._core``, the PyO3 glue over the Rust core (crates/thelen-py/src/lib.rs).

Private: the public API is ``thelen``. Arrays are contiguous float64; a
column ``(n,)`` may also have length 1 (one value for all ``n`` states).
Errors of the core arrive as the typed exceptions of ``thelen.errors``
(``index``: the flat position of the state or muscle).
"""

from typing import Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import ThelenError

_Array = NDArray[np.float64]
#: (name, symbol, unit, description, default, (lo, lo_open, hi, hi_open, expected))
_ParamRow = tuple[str, str, str, str, float, tuple[float, bool, float, bool, str]]
#: (kind: 0 constant, 1 linear, 2 steps, 3 natural cubic spline; times; coefficients (rows * pieces * 4, flat); rows; initial values (rows))
_Signal = tuple[int, _Array, _Array, int, _Array]

__version__: str
"""The crates' version (Cargo.toml), the package's version."""
OUTPUTS: list[str]
"""The quantities of ``evaluate`` for ``"opensim2"``, in its row order."""
OUTPUTS_OPENSIM4: list[str]
"""The quantities of ``evaluate`` for ``"opensim4"``, in its row order."""
FIELDS: list[str]
"""The parameter names of ``"opensim2"``, in the order ``params`` takes them."""
FIELDS_OPENSIM4: list[str]
"""The parameter names of ``"opensim4"``, in the order ``params`` takes them."""
PARAMS: list[_ParamRow]
"""The parameter table of ``"opensim2"`` (crates/thelen/src/params.rs ``TABLE``), in ``FIELDS`` order."""
PARAMS_OPENSIM4: list[_ParamRow]
"""The parameter table of ``"opensim4"`` (crates/thelen/src/opensim4/params.rs ``TABLE``)."""
SIGNIFICANT_REAL: float
"""SimTK's SignificantReal, eps^(7/8): OpenSim's "not zero"."""
SIM_OUTPUTS: list[str]
"""The rows of ``simulate`` for ``"opensim2"``: states, inputs, then ``OUTPUTS``."""
SIM_OUTPUTS_OPENSIM4: list[str]
"""The rows of ``simulate`` for ``"opensim4"``."""
MAX_THREADS: int
"""The most worker threads a call may ask for (4 per core)."""

def evaluate(
    formulation: str,
    params: Sequence[_Array],
    activation: _Array,
    fiber_length: _Array,
    mtu_length: _Array,
    excitation: Optional[_Array],
    mtu_speed: _Array,
    n: int,
    threads: Optional[int] = None,
) -> _Array:
    """Every quantity of ``n`` states: shape (len(OUTPUTS of the formulation), n)."""

def derivatives(
    formulation: str,
    params: Sequence[_Array],
    excitation: _Array,
    activation: _Array,
    fiber_length: _Array,
    mtu_length: _Array,
    mtu_speed: _Array,
    n: int,
    threads: Optional[int] = None,
) -> _Array:
    """The state derivatives (activation rate, fiber velocity) of ``n`` states: shape (2, n)."""

def active_force_length(norm_fiber_length: _Array, kshape_active: _Array, n: int) -> _Array:
    """The Gaussian active force-length curve (opensim2), elementwise: shape (n,)."""

def passive_force_length(norm_fiber_length: _Array, fmax_muscle_strain: _Array, kshape_passive: _Array, n: int) -> _Array:
    """The exponential passive force-length curve (opensim2), elementwise: shape (n,)."""

def tendon_force_length(tendon_strain: _Array, fmax_tendon_strain: _Array, n: int) -> _Array:
    """The tendon force-strain curve (opensim2), elementwise: shape (n,)."""

def force_velocity(norm_fiber_velocity: _Array, af: _Array, flen: _Array, n: int) -> _Array:
    """The force-velocity multiplier (opensim2), elementwise: shape (n,)."""

def force_velocity_inverse(
    contractile_force: _Array,
    activation: _Array,
    active_force_length: _Array,
    af: _Array,
    flen: _Array,
    damping: _Array,
    n: int,
) -> _Array:
    """The normalized fiber velocity from the contractile force (opensim2), elementwise: shape (n,)."""

def simulate(
    formulation: str,
    params: _Array | Sequence[_Array],
    n: int,
    t_out: _Array,
    excitation: float | _Signal,
    mtu_length: float | _Signal,
    initial_activation: float | _Array,
    initial_fiber_length: float | _Array,
    rtol: float,
    atol_activation: float,
    atol_fiber_length: float | _Array,
    h_max: float,
    max_steps: int,
    events: bool,
    threads: Optional[int] = None,
    outputs: Optional[Sequence[int]] = None,
) -> tuple[_Array, NDArray[np.int64], Optional[list[Optional[ThelenError]]]]:
    """Integrate ``n`` muscles. Lean forms: ``params`` one (F,) array of one muscle's fields (shared by
    all) or one column per field; a float for a constant signal; a float for an initial state or
    ``atol_fiber_length`` shared by all (NaN initial state: the default start). Returns (rows of the
    chosen SIM_OUTPUTS, each n * len(t_out) values; the stats, int64 rows accepted, rejected,
    evaluations, events, segments, each n values; None when every muscle succeeded, else per muscle
    None or its typed error)."""

def equilibrium(
    formulation: str,
    params: Sequence[_Array],
    activation: _Array,
    mtu_length: _Array,
    n: int,
    threads: Optional[int] = None,
) -> _Array:
    """The isometric fiber length of ``n`` states: shape (n,)."""

def equilibrium_opensim(
    formulation: str,
    params: Sequence[_Array],
    activation: _Array,
    mtu_length: _Array,
    mtu_speed: _Array,
    n: int,
    threads: Optional[int] = None,
) -> _Array:
    """OpenSim's initial fiber equilibrium (opensim3, opensim3.0: OpenSim 3.x's; opensim4: OpenSim 4.6's) of ``n``
    states: rows fiber length, status (0 converged, 1 at the minimum length, 2 failed), iterations; shape (3, n)."""

def evaluate_one(
    formulation: str,
    params: _Array,
    activation: float,
    fiber_length: float,
    mtu_length: float,
    excitation: Optional[float],
    mtu_speed: float,
) -> _Array:
    """``evaluate`` of one state of one muscle from plain numbers (``params``: every field, in order): shape (Q,)."""

def natural_cubic(times: _Array, values: _Array, rows: int) -> _Array:
    """The natural cubic splines through (times, values[r]) (values: rows * K, flat): coefficients, rows * (K - 1) * 4, flat."""

def format_rows(values: _Array, cols: int, sep: str) -> bytes:
    """Rows of ``cols`` values (``values``: rows * cols, flat, row-major) as text: each value
    ``%.17g`` (Python's ``"%.17g" % v``, byte for byte), joined by ``sep``, each row ended by ``\\n``."""

def check_times(times: _Array) -> tuple[int, int]:
    """Knot times in one pass: (0, -1) when good; (1, i) non-finite at i, (2, i) times[i+1] <= times[i], (3, 0) the span overflows."""

def first_non_finite(values: _Array) -> int:
    """The first index of a non-finite value, or -1."""

def first_outside(values: _Array, lo: float, hi: float) -> int:
    """The first index of a value below lo or above hi (hi NaN: no bound), or -1."""

def check_pieces(times: _Array, values: _Array, coef: _Array, rows: int, tol: float) -> tuple[int, int, int, float, float, float]:
    """A signal's pieces against its knots: (0, ...) good, (1, r, i, ...) a non-finite coefficient, (2, r, i, end, err, scale) a missed knot."""

def cubic_outside(times: _Array, coef: _Array, rows: int, lo: float, hi: float) -> tuple[int, int, int, float, float]:
    """A cubic's first extremum between knots outside [lo, hi]: (root, row, piece, s, value), root -1 if none."""

class Stepper:
    """N muscles of one formulation advanced one step at a time (behind ``thelen.Muscles``)."""

    activation: _Array
    fiber_length: _Array
    h_next: _Array
    time: float
    failure: Optional[str]
    last_stats: dict[str, int]

    def __init__(
        self,
        formulation: str,
        params: Sequence[_Array],
        n: int,
        activation: _Array,
        fiber_length: _Array,
        time: float,
        rtol: float,
        atol_activation: float,
        atol_fiber_length: _Array,
        h_max: float,
        max_steps: int,
        events: bool,
        outputs: Sequence[int],
        threads: Optional[int] = None,
    ) -> None: ...
    def step(self, dt: float, excitation: object, mtu_length: object, mtu_speed: object = 0.0, out: Optional[_Array] = None) -> _Array:
        """Advance by ``dt``; the outputs at the new time, (N,) for one quantity, else (Q, N)."""
    def set_state(self, activation: _Array, fiber_length: _Array, time: float) -> None:
        """Set every state and the time (a fresh start)."""
    def set_h_next(self, h: _Array) -> None:
        """Set each muscle's next step size."""
    def copy(self) -> "Stepper":
        """An independent copy (states, time, step sizes, failure)."""
