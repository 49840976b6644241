//! The mission from the ground to the ground: team moves ([`leg`]) and the state machine of
//! its phases ([`ground`]), pure (the executor feeds them measurements and the time).

pub mod ground;
pub mod leg;

pub use ground::{
    Cables, GroundFlight, GroundGeometry, Guidance, Motion, Observation, Request, Stage,
    ground_preflight,
};
pub use leg::{Leg, LegState};
