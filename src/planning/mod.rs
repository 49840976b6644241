//! Planning for aerial manipulation (paper Sect. 5.1, DESIGN Sect. 8): robot configurations for
//! a payload trajectory, chosen by sampling the inverse problem's free parameters.
//!
//! Pure library code: no I/O, no clock, no async.
//!
//! - [`trajectory`]: payload trajectories (JSON), their validation and the named examples.
//! - [`planner`]: the sampler, the feasibility screen and the choice by distance or frequency.
//! - [`plan`](mod@plan): the serializable plan report.
//!
//! ```
//! use skyhook::config::Config;
//! use skyhook::planning::{Metric, PlanOptions, Trajectory, plan};
//!
//! let config = Config::default();
//! let trajectory = Trajectory::example("rotate120").unwrap();
//! let options = PlanOptions { metric: Metric::Distance, samples: 500, seed: 1 };
//! let p = plan(&config, &trajectory, &options).unwrap();
//! assert_eq!(p.waypoints.len(), 2);
//! assert!(p.totals.min_cone_margin >= config.limits.cone_delta);
//! ```

pub mod plan;
pub mod planner;
pub mod trajectory;

pub use plan::{Metric, Plan, PlanTotals, PlannedWaypoint, Rejections, Selection};
pub use planner::{
    MAX_SAMPLES, MAX_TOTAL_SAMPLES, PlanError, PlanOptions, Planner, configuration_distance, plan,
    sample_params, stability_measure,
};
pub use trajectory::{EXAMPLES, MAX_WAYPOINTS, Trajectory, TrajectoryError, Waypoint};
