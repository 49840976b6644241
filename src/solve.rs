//! The mechanics as stateless calls with JSON-ready reports, shared by the command line
//! (`skyhook solve ...`) and the HTTP API (`POST /api/v1/solve/...`), so both print the same
//! fields with the same names and units (m, rad, N).

use crate::config::Config;
use crate::mechanics::direct::DirectSolver;
use crate::mechanics::feasibility::{Limits, VehicleLimits, check_inverse};
use crate::mechanics::inverse::{InverseOutcome, InverseParams, solve_inverse};
use crate::mechanics::{EulerPose, InputError, Payload, Vec3, ViolationKind};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Largest magnitude of any number in a request (m for positions, rad for angles,
/// dimensionless for the free parameters): far beyond any lab, and small enough that the
/// arithmetic on it stays finite.
pub const MAX_ABS_INPUT: f64 = 1e6;

/// Bad input to a stateless call (as opposed to "no solution", which is a status).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Rejected by the mechanics (a non-finite value).
    #[error(transparent)]
    Input(#[from] InputError),
    /// A finite value beyond [`MAX_ABS_INPUT`].
    #[error("`{field}` must be within +-{max_abs:e}, got {value}")]
    OutOfRange {
        /// JSON path of the value, e.g. `params[0]`.
        field: String,
        /// The value.
        value: f64,
        /// The bound.
        max_abs: f64,
    },
}

impl SolveError {
    /// The offending field.
    pub fn field(&self) -> &str {
        match self {
            SolveError::Input(InputError::NonFinite { field, .. }) => field,
            SolveError::OutOfRange { field, .. } => field,
        }
    }
}

fn in_range<'a>(values: impl IntoIterator<Item = (String, &'a f64)>) -> Result<(), SolveError> {
    for (field, &value) in values {
        if value.abs() > MAX_ABS_INPUT {
            return Err(SolveError::OutOfRange {
                field,
                value,
                max_abs: MAX_ABS_INPUT,
            });
        }
    }
    Ok(())
}

/// Input of the direct problem.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DirectRequest {
    /// Robot positions q_i in W (m).
    #[schemars(inner(inner(range(min = -MAX_ABS_INPUT, max = MAX_ABS_INPUT))))]
    pub robots: [[f64; 3]; 3],
}

/// Input of the inverse problem.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InverseRequest {
    /// The desired payload pose.
    #[schemars(with = "SolvePose")]
    pub pose: EulerPose,
    /// The free parameters (x1^, y1^, y2^).
    #[schemars(inner(range(min = -MAX_ABS_INPUT, max = MAX_ABS_INPUT)))]
    pub params: [f64; 3],
}

/// The JSON Schema of the inverse problem's pose: [`EulerPose`] with every number within
/// +-[`MAX_ABS_INPUT`] (the solver answers any such pose, feasible or not).
pub struct SolvePose;

impl JsonSchema for SolvePose {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "SolvePose".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let number = serde_json::json!({
            "type": "number",
            "minimum": -MAX_ABS_INPUT,
            "maximum": MAX_ABS_INPUT,
        });
        schemars::json_schema!({
            "description": "A payload pose: centre of mass (x, y, z) in W (m) and Z-Y-X Euler \
                            angles (rad)",
            "type": "object",
            "additionalProperties": false,
            "required": ["position", "roll", "pitch", "yaw"],
            "properties": {
                "position": {
                    "type": "array",
                    "items": number,
                    "minItems": 3,
                    "maxItems": 3,
                },
                "roll": number,
                "pitch": number,
                "yaw": number,
            },
        })
    }
}

/// The direct problem's answer.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct DirectOutput {
    /// How the solve ended.
    pub status: crate::mechanics::DirectStatusKind,
    /// `certified_newton` or `socp`: which method answered.
    pub method: crate::mechanics::DirectMethod,
    /// Why the solver stopped, for `numerical_trouble`.
    pub detail: Option<String>,
    /// The payload pose (null unless solved with a non-degenerate triangle).
    pub pose: Option<EulerPose>,
    /// Attachment points p_i in W (m).
    pub attachments: Option<[[f64; 3]; 3]>,
    /// Cable tensions (N), from the SOCP duals.
    pub tensions: Option<[f64; 3]>,
    /// Statics residual |W lambda + g|.
    pub residual: Option<f64>,
    /// max_ij | |p_i - p_j| - r_ij | (m).
    pub rigidity_error: Option<f64>,
    /// True when the relaxed optimum is a rigid pose.
    pub rigid: bool,
    /// min_ij eta_ij (null when not solved or A_i singular).
    pub cone_margin: Option<f64>,
    /// eta_ij per robot (null when not solved or A_i singular).
    pub eta: Option<[[f64; 3]; 3]>,
    /// True when Proposition 1 guarantees this is the only equilibrium.
    pub unique: bool,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The solver's time (microseconds).
    pub solve_time_us: f64,
}

/// The inverse problem's answer.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
pub struct InverseOutput {
    /// The requested pose.
    pub pose: EulerPose,
    /// Robot positions q_i in W (m); null when the payload would be upside down.
    pub robots: Option<[[f64; 3]; 3]>,
    /// Attachment points p_i in W (m).
    pub attachments: Option<[[f64; 3]; 3]>,
    /// Cable tensions (N).
    pub tensions: Option<[f64; 3]>,
    /// Statics residual of the configuration.
    pub residual: Option<f64>,
    /// min_ij eta_ij.
    pub cone_margin: Option<f64>,
    /// eta_ij per robot.
    pub eta: Option<[[f64; 3]; 3]>,
    /// True when no constraint of Q_M (with the vehicle constraints) is violated.
    pub feasible: bool,
    /// One sentence per violated constraint, starting with its kind.
    pub violations: Vec<String>,
    /// The kinds of the violated constraints.
    pub violation_kinds: Vec<ViolationKind>,
}

fn arr(p: &Vec3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn finite_or_none(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The cone coordinates when all are finite (a singular A_i gives NaN, which JSON cannot hold).
fn finite_eta(eta: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    eta.iter().flatten().all(|x| x.is_finite()).then_some(eta)
}

/// Solves the direct problem with a (reusable) solver.
pub fn direct(solver: &mut DirectSolver, req: &DirectRequest) -> Result<DirectOutput, SolveError> {
    in_range(req.robots.iter().enumerate().flat_map(|(i, q)| {
        q.iter()
            .enumerate()
            .map(move |(k, v)| (format!("robots[{i}][{k}]"), v))
    }))?;
    let robots = req.robots.map(Vec3::from);
    let rep = solver.solve(&robots)?;
    let detail = match &rep.status {
        crate::mechanics::DirectStatus::NumericalTrouble(d) => Some(d.clone()),
        _ => None,
    };
    let eq = rep.equilibrium.as_ref();
    Ok(DirectOutput {
        status: rep.status.kind(),
        method: rep.method,
        detail,
        pose: eq.and_then(|e| e.pose).map(|p| p.to_euler_pose()),
        attachments: eq.map(|e| e.attachments_m.map(|p| arr(&p))),
        tensions: eq.map(|e| e.tensions_n),
        residual: eq.map(|e| e.residual),
        rigidity_error: eq.map(|e| e.rigidity_error_m),
        rigid: eq.is_some_and(|e| e.rigid()),
        cone_margin: eq.and_then(|e| finite_or_none(e.cone.margin)),
        eta: eq.and_then(|e| finite_eta(e.cone.eta)),
        unique: eq.is_some_and(|e| e.unique()),
        iterations: rep.iterations,
        solve_time_us: rep.solve_time_s * 1e6,
    })
}

/// Solves the inverse problem and checks the configuration against the config's limits.
pub fn inverse(config: &Config, req: &InverseRequest) -> Result<InverseOutput, SolveError> {
    req.pose.check("pose")?;
    let p = &req.pose;
    in_range(
        p.position
            .iter()
            .enumerate()
            .map(|(k, v)| (format!("pose.position[{k}]"), v))
            .chain([
                ("pose.roll".to_string(), &p.roll),
                ("pose.pitch".to_string(), &p.pitch),
                ("pose.yaw".to_string(), &p.yaw),
            ])
            .chain(
                req.params
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (format!("params[{k}]"), v)),
            ),
    )?;
    let payload = Payload::from_config(&config.payload);
    let pose = req.pose.to_pose();
    let outcome = solve_inverse(&payload, &pose, &InverseParams::from_array(req.params))?;
    let limits = Limits {
        limits: &config.limits,
        workspace: &config.workspace,
    };
    let vehicle = VehicleLimits::from_config(&config.limits, &config.vehicle);
    let violations = check_inverse(&outcome, limits, &vehicle);
    let sol = match &outcome {
        InverseOutcome::Solved(s) => Some(s),
        InverseOutcome::UpsideDown { .. } => None,
    };
    Ok(InverseOutput {
        pose: req.pose,
        robots: sol.map(|s| s.robots_m.map(|p| arr(&p))),
        attachments: sol.map(|s| s.attachments_m.map(|p| arr(&p))),
        tensions: sol.map(|s| s.tensions_n),
        residual: sol.map(|s| s.residual(&payload, &pose)),
        cone_margin: sol.and_then(|s| finite_or_none(s.cone.margin)),
        eta: sol.and_then(|s| finite_eta(s.cone.eta)),
        feasible: violations.is_empty(),
        violations: violations.iter().map(|v| v.to_string()).collect(),
        violation_kinds: violations.iter().map(|v| v.kind()).collect(),
    })
}
