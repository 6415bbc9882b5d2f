//! thelen: the Thelen 2003 muscle-tendon model exactly as OpenSim defines it,
//! in four formulations: `"opensim2"`, OpenSim 2.x's `Thelen2003Muscle`
//! (4.x `Thelen2003Muscle_Deprecated`; `docs/model.md`, after C. T. John,
//! "Complete Description of the Thelen2003Muscle Model"), `"opensim4"`,
//! OpenSim 4.x's `Thelen2003Muscle` (`docs/opensim4.md`, module
//! [`opensim4`]), and its OpenSim 3.x variants `"opensim3"` and
//! `"opensim3.0"` (`docs/opensim3.md`, module [`opensim3`]); after D. G. Thelen (2003), "Adjustment of muscle
//! mechanics model parameters to simulate dynamic contractions in older
//! adults", J Biomech Eng 125:70-77. All share the integrator, the
//! lockstep lanes and the batches through [`formulation::Formulation`].
//!
//! One file per concept: `params`, `curves`, `muscle`, `equilibrium`,
//! `dopri5` (the integrator), `batch` (rayon over independent muscles),
//! `lanes` (many muscles side by side, vectorized), `fastmath` (the
//! branch-free `exp` and `ln(1 + u)` of the lanes), `error`.

pub mod batch;
pub mod curves;
pub mod dopri5;
pub mod equilibrium;
pub mod error;
pub mod fastmath;
pub mod formulation;
pub mod lanes;
pub mod muscle;
pub mod opensim2;
pub mod opensim3;
pub mod opensim4;
pub mod params;
pub mod signal;
pub mod simulate;
pub mod stepper;

pub use error::ThelenError;
pub use formulation::{Formulation, LaneKernel};
pub use muscle::{derivatives, evaluate, Muscle, Outputs, OUTPUTS};
pub use params::MuscleParams;
