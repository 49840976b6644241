//! The mission from the ground to the ground: team moves ([`leg`]), the state machine of its
//! phases ([`ground`]) and the vehicles' readiness in preflight ([`ready`]), pure (the
//! executor feeds them measurements and the time).

pub mod ground;
pub mod leg;
pub mod ready;

pub use ground::{
    AdoptRefusal, Cables, Choice, GroundFlight, GroundGeometry, Guidance, HoldRefusal, Motion,
    NotAirborne, Observation, Rejoin, Request, Resume, Stage, airborne_geometry, ground_preflight,
};
pub use leg::{Leg, LegState};
pub use ready::{Readiness, vehicles_ready};
