//! The mission from the ground to the ground: team moves ([`leg`]) and the state machine of
//! its phases ([`ground`]), pure (the executor feeds them measurements and the time).

pub mod ground;
pub mod leg;

pub use ground::{
    Cables, Choice, GroundFlight, GroundGeometry, Guidance, HoldRefusal, Motion, Observation,
    Rejoin, Request, Resume, Stage, ground_preflight,
};
pub use leg::{Leg, LegState};
