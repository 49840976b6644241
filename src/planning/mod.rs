//! Planning for aerial manipulation (paper Sect. 5.1, docs/DESIGN.md Sect. 8): robot configurations for
//! a payload trajectory, chosen by sampling the inverse problem's free parameters.
//!
//! Pure library code: no I/O, no clock, no async.
//!
//! - [`trajectory`]: payload trajectories (JSON), their validation and the named examples.
//! - [`densify`](mod@densify): the poses planned for, inserted between waypoints within the
//!   step bounds.
//! - [`planner`]: the sampler, the feasibility screen and the choice by distance or frequency.
//! - `search` (private): the choice as a shortest path over the poses' candidates
//!   with every robot step bounded.
//! - [`plan`](mod@plan): the serializable plan report.
//! - [`landing`]: where the vehicles land around the payload on the floor, and in which order.
//!
//! ```
//! use skyhook::config::Config;
//! use skyhook::planning::{Metric, PlanOptions, Trajectory, plan};
//!
//! let config = Config::default();
//! let trajectory = Trajectory::example("rotate120").unwrap();
//! let options = PlanOptions { metric: Metric::Distance, samples: 500, seed: 1 };
//! let p = plan(&config, &trajectory, &options).unwrap();
//! // Two waypoints 120 deg apart in yaw, densified into 21 turns of at most 0.1 rad.
//! assert_eq!((p.trajectory_waypoints, p.waypoints.len()), (2, 22));
//! assert!(p.totals.min_cone_margin >= config.limits.cone_delta);
//! assert!(p.totals.max_robot_step_m <= config.planner.max_robot_step_m);
//! ```

pub mod densify;
pub mod landing;
pub mod plan;
pub mod planner;
mod search;
pub mod trajectory;

pub use densify::{DensePose, MAX_POSES, densify};
pub use landing::{
    LandingInfeasible, LandingLayout, LandingOutcome, LandingRequest, landing_layout,
};
pub use plan::{Metric, Plan, PlanTotals, PlannedWaypoint, Rejections, Selection};
pub use planner::{
    MAX_SAMPLES, MAX_TOTAL_SAMPLES, PlanError, PlanOptions, PlanRun, Planner, PoseRef, Step,
    configuration_distance, plan, sample_params,
};
pub use trajectory::{
    EXAMPLES, MAX_WAYPOINTS, MIN_WAYPOINTS, Trajectory, TrajectoryError, Waypoint,
};
