//! A mission's track: what the station computed at each control step (desired pose, goals,
//! cone coordinates, tensions, progress, errors, setpoints), recorded beside the mission's tlog
//! and read back, decimated, for replays (`GET /api/v1/missions/{id}/track`).
//!
//! The track is its own file, `<tlog_dir>/<mission>.track.jsonl` beside `<mission>.tlog`, one
//! JSON [`TrackRecord`] per line, rather than NAMED_VALUE / DEBUG_VECT frames in the tlog:
//! - the tlog stays what QGroundControl expects, the frames that crossed the links, with no
//!   ground-station frames that were never sent to anybody;
//! - one control step is ~40 numbers: DEBUG_VECT carries 3 floats and NAMED_VALUE_FLOAT one
//!   under a 10-character name, so a step would be 15-40 frames of f32 and a reader would have
//!   to regroup them by time; a line of JSON is the step itself, in f64, self-describing, and
//!   the replay endpoint reads it with the same serde types the station wrote it with;
//! - like the tlog, each record is one `write` on an unbuffered file, so a crash loses at most
//!   the record being written (the reader skips a torn last line).
//!
//! Everything here is pure but the writer and the reader; time is passed in.

use crate::config::Config;
use crate::control::MavAttitudeSetpoint;
use crate::frames::{euler_from_rotation, rotation_angle_between, world_flu_from_q_ned_frd};
use crate::gateway::mission::MissionPhase;
use crate::mechanics::{EulerPose, Pose, Vec3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// File name suffix of a mission's track, next to `<mission>.tlog`.
pub const TRACK_SUFFIX: &str = ".track.jsonl";

/// Window of the setpoint rate meter (s): the rate is the count of setpoints sent in the last
/// second.
pub const RATE_WINDOW_S: f64 = 1.0;

/// The team's errors against its references at one following step: the one mapping from a
/// step to the errors the dashboard plots and the mission's RMS metrics (paper Table 1)
/// average.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackErrors {
    /// Each robot's distance from the closest point q_i(s*) of its planned path, cross-track
    /// (m).
    pub robot_m: [f64; 3],
    /// Each robot's along-track lag: how far q_i(s*) is behind the time-indexed reference
    /// q_i(s_ref) (m).
    pub robot_along_track_m: [f64; 3],
    /// Distance of the payload's centre of mass from its reference (m).
    pub payload_com_m: f64,
    /// Angle between the payload's attitude and its reference (deg).
    pub payload_orientation_deg: f64,
}

impl TrackErrors {
    /// The errors of robots at `q` against the closest configuration `closest` = q(s*) and
    /// the time-indexed `reference` = q(s_ref), and of the payload at `pose` against `desired`.
    pub fn between(
        q: &[Vec3; 3],
        closest: &[Vec3; 3],
        reference: &[Vec3; 3],
        pose: &Pose,
        desired: &Pose,
    ) -> TrackErrors {
        TrackErrors {
            robot_m: std::array::from_fn(|i| (q[i] - closest[i]).norm()),
            robot_along_track_m: std::array::from_fn(|i| (reference[i] - closest[i]).norm()),
            payload_com_m: (pose.position_m - desired.position_m).norm(),
            payload_orientation_deg: rotation_angle_between(
                &pose.world_from_body,
                &desired.world_from_body,
            )
            .to_degrees(),
        }
    }
}

/// What the executor computed at one control step while flying a plan (streaming, entering
/// OFFBOARD or following).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StepSample {
    /// When (s, gateway clock).
    pub t_s: f64,
    /// The mission's phase at this step.
    pub phase: MissionPhase,
    /// Progress s* along the plan (the closest point), in [0, waypoints - 1].
    pub progress_s: f64,
    /// The time-indexed reference's parameter s_ref (advances at the path speed while
    /// following).
    pub reference_s: Option<f64>,
    /// Robot positions from motion capture (m, world).
    pub robots_m: [[f64; 3]; 3],
    /// The goals the robots' laws drive to (m, world).
    pub goals_m: Option<[[f64; 3]; 3]>,
    /// The payload's pose from motion capture.
    pub payload: EulerPose,
    /// The payload's reference at s*: the equilibrium of the planned configuration q(s*).
    pub desired: Option<EulerPose>,
    /// Cable tensions the statics predict at the measured configuration (N), when finite.
    pub tensions_n: Option<[f64; 3]>,
    /// The nine cone coordinates eta_ij of Proposition 1 of the measured robots about their
    /// equilibrium (row i: cable i), what the team failsafe judges; when it is rigid.
    pub eta: Option<[[f64; 3]; 3]>,
    /// The smallest cone coordinate of each cable, min_j eta_ij.
    pub cone_min: Option<[f64; 3]>,
    /// The cone margin (the smallest of all nine).
    pub cone_margin: Option<f64>,
    /// The errors against the references, while following.
    pub errors: Option<TrackErrors>,
}

/// The attitude setpoint last sent to a vehicle, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CommandedSetpoint {
    /// When it was sent (s, gateway clock).
    pub t_s: f64,
    /// Commanded roll, pitch, yaw of the body (FLU) in the world frame, Z-Y-X (rad).
    pub attitude_rad: [f64; 3],
    /// Commanded collective thrust, normalized to [0, 1] as SET_ATTITUDE_TARGET carries it.
    pub thrust: f64,
}

impl CommandedSetpoint {
    /// The setpoint `sp` sent at `t_s`, or `None` if its quaternion is not a rotation.
    pub fn from_mav(t_s: f64, sp: &MavAttitudeSetpoint) -> Option<CommandedSetpoint> {
        let r = world_flu_from_q_ned_frd(sp.q_ned_frd)?;
        let (roll, pitch, yaw) = euler_from_rotation(&r);
        Some(CommandedSetpoint {
            t_s,
            attitude_rad: [roll, pitch, yaw],
            thrust: f64::from(sp.thrust_normalized),
        })
    }
}

/// What the station commands one vehicle: the last setpoint and the rate of setpoints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VehicleSetpoint {
    /// The last setpoint sent, if any.
    pub commanded: Option<CommandedSetpoint>,
    /// Setpoints sent in the last [`RATE_WINDOW_S`], per second (Hz).
    pub rate_hz: f64,
}

/// Counts events (setpoints sent) over a sliding window of [`RATE_WINDOW_S`].
#[derive(Debug, Clone, Default)]
pub struct RateMeter {
    times_s: VecDeque<f64>,
}

impl RateMeter {
    /// Counts one event at `t_s`.
    pub fn tick(&mut self, t_s: f64) {
        self.times_s.push_back(t_s);
        self.forget_before(t_s - RATE_WINDOW_S);
    }

    fn forget_before(&mut self, t_s: f64) {
        while self.times_s.front().is_some_and(|&t| t <= t_s) {
            self.times_s.pop_front();
        }
    }

    /// Events in (`now_s` - [`RATE_WINDOW_S`], `now_s`], per second (Hz).
    pub fn rate_hz(&self, now_s: f64) -> f64 {
        let since = now_s - RATE_WINDOW_S;
        self.times_s
            .iter()
            .filter(|&&t| t > since && t <= now_s)
            .count() as f64
            / RATE_WINDOW_S
    }
}

/// One line of a track file: the executor's step and what the station knew beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackRecord {
    /// The control step.
    #[serde(flatten)]
    pub step: StepSample,
    /// Each vehicle's attitude as it reports it (roll, pitch, yaw in the world frame, rad).
    pub attitudes_rad: Vec<Option<[f64; 3]>>,
    /// What the station commanded each vehicle, after this step.
    pub setpoints: Vec<VehicleSetpoint>,
}

/// Where a mission's files are: `api.data_dir` / `mission.tlog_dir` / `<id>.tlog` and
/// `<id>.track.jsonl` (an absolute `mission.tlog_dir` is used as it is).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissionFiles {
    /// The tlog (QGroundControl's format).
    pub tlog: PathBuf,
    /// The track (JSON lines of [`TrackRecord`]).
    pub track: PathBuf,
}

impl MissionFiles {
    /// The files of mission `id` under `config` (characters other than ASCII letters, digits,
    /// `-` and `_` in the id become `_`).
    pub fn of(config: &Config, id: &str) -> MissionFiles {
        let safe: String = id
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let dir = Path::new(&config.api.data_dir).join(&config.mission.tlog_dir);
        MissionFiles {
            tlog: dir.join(format!("{safe}.tlog")),
            track: dir.join(format!("{safe}{TRACK_SUFFIX}")),
        }
    }
}

/// Why a track could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// The file could not be created, written or read.
    #[error("track {path}: {source}")]
    Io {
        /// The track's path.
        path: String,
        /// The operating system's error.
        source: io::Error,
    },
    /// A record could not be serialized (a value serde cannot write).
    #[error("track record: {0}")]
    Encode(#[from] serde_json::Error),
}

fn io_error(path: &Path) -> impl Fn(io::Error) -> TrackError + '_ {
    move |source| TrackError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Appends [`TrackRecord`]s to a track file.
#[derive(Debug)]
pub struct TrackWriter {
    file: File,
    path: PathBuf,
    line: Vec<u8>,
    records: u64,
}

impl TrackWriter {
    /// Creates (or truncates) the track at `path`, creating its directory.
    pub fn create(path: impl AsRef<Path>) -> Result<TrackWriter, TrackError> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io_error(&path))?;
        }
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(&path)
            .map_err(io_error(&path))?;
        Ok(TrackWriter {
            file,
            path,
            line: Vec::with_capacity(2048),
            records: 0,
        })
    }

    /// The track's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Appends one record as one line, with one `write` call.
    pub fn append(&mut self, record: &TrackRecord) -> Result<(), TrackError> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, record)?;
        self.line.push(b'\n');
        self.file
            .write_all(&self.line)
            .map_err(io_error(&self.path))?;
        self.records += 1;
        Ok(())
    }
}

/// A track read back, decimated: every `stride`-th record and the last one.
#[derive(Debug, Clone, PartialEq)]
pub struct DecimatedTrack {
    /// Records in the file: its lines, less the damaged ones found among those kept.
    pub total: usize,
    /// One record kept out of every `stride` (1: all).
    pub stride: usize,
    /// Lines that were not a record (a torn last line after a crash, or damage), skipped.
    pub skipped: usize,
    /// The records kept, oldest first.
    pub records: Vec<TrackRecord>,
}

/// The stride k that keeps at most `max_points` (at least 2: the first and the last) of
/// `total` records: records 0, k, 2k, ... and the last one.
pub fn stride_for(total: usize, max_points: usize) -> usize {
    let max = max_points.max(2);
    if total <= max {
        1
    } else {
        // floor((total - 1) / k) + 1 <= max - 1 + 1, and one more (the last) only when
        // (total - 1) is not a multiple of k, i.e. when floor((total - 1) / k) < max - 1.
        (total - 1).div_ceil(max - 1)
    }
}

/// Reads the track at `path`, keeping at most `max_points` records (evenly spaced, the last
/// one always). Two passes: the first counts the lines, the second parses only those kept (and
/// ignores lines appended in between, while the mission flies).
pub fn read_track(path: &Path, max_points: usize) -> Result<DecimatedTrack, TrackError> {
    let open = || File::open(path).map(BufReader::new).map_err(io_error(path));
    let mut lines = 0usize;
    for line in open()?.split(b'\n') {
        if !line.map_err(io_error(path))?.is_empty() {
            lines += 1;
        }
    }
    let stride = stride_for(lines, max_points.max(1));
    let mut records = Vec::with_capacity(lines.div_ceil(stride) + 1);
    let mut skipped = 0;
    let mut k = 0usize;
    for line in open()?.split(b'\n') {
        let line = line.map_err(io_error(path))?;
        if line.is_empty() {
            continue;
        }
        if k == lines {
            // Appended since the count (the mission is flying): left for the next read.
            break;
        }
        let keep = k.is_multiple_of(stride) || k + 1 == lines;
        k += 1;
        if !keep {
            continue;
        }
        match serde_json::from_slice::<TrackRecord>(&line) {
            Ok(r) => records.push(r),
            Err(_) => skipped += 1,
        }
    }
    Ok(DecimatedTrack {
        total: lines - skipped,
        stride,
        skipped,
        records,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::rotation_from_euler;

    fn sample(t_s: f64) -> TrackRecord {
        let pose = EulerPose {
            position: [0.4, 0.3, 1.0],
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.1,
        };
        TrackRecord {
            step: StepSample {
                t_s,
                phase: MissionPhase::Following,
                progress_s: t_s / 10.0,
                reference_s: Some(t_s / 9.0),
                robots_m: [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.5, 0.9, 2.0]],
                goals_m: Some([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.5, 0.9, 2.0]]),
                payload: pose,
                desired: Some(pose),
                tensions_n: Some([0.8, 0.8, 0.85]),
                eta: Some([[0.1, 0.2, 0.3], [0.2, 0.1, 0.4], [0.5, 0.3, 0.05]]),
                cone_min: Some([0.1, 0.1, 0.05]),
                cone_margin: Some(0.05),
                errors: Some(TrackErrors {
                    robot_m: [0.01, 0.02, 0.03],
                    robot_along_track_m: [0.04, 0.04, 0.05],
                    payload_com_m: 0.02,
                    payload_orientation_deg: 1.5,
                }),
            },
            attitudes_rad: vec![Some([0.0, 0.01, 0.0]), None, Some([0.0; 3])],
            setpoints: vec![VehicleSetpoint::default(); 3],
        }
    }

    #[test]
    fn errors_are_distances_and_the_rotation_angle() {
        let q = [
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(1.0, 0.0, 2.0),
            Vec3::new(0.5, 0.9, 2.0),
        ];
        let mut closest = q;
        closest[1].x += 0.3;
        closest[2].z -= 0.4;
        let mut reference = closest;
        reference[0].y += 0.25;
        let pose = Pose {
            position_m: Vec3::new(0.5, 0.3, 1.0),
            world_from_body: rotation_from_euler(0.0, 0.0, 0.2),
        };
        let desired = Pose {
            position_m: Vec3::new(0.5, 0.3 + 0.05, 1.0),
            world_from_body: rotation_from_euler(0.0, 0.0, 0.2 + 10f64.to_radians()),
        };
        let e = TrackErrors::between(&q, &closest, &reference, &pose, &desired);
        assert_eq!(e.robot_m[0], 0.0);
        assert!((e.robot_m[1] - 0.3).abs() < 1e-12);
        assert!((e.robot_m[2] - 0.4).abs() < 1e-12);
        assert!((e.robot_along_track_m[0] - 0.25).abs() < 1e-12);
        assert_eq!(e.robot_along_track_m[1..], [0.0, 0.0]);
        assert!((e.payload_com_m - 0.05).abs() < 1e-12);
        assert!((e.payload_orientation_deg - 10.0).abs() < 1e-9);
    }

    #[test]
    fn the_rate_is_the_count_of_the_last_second() {
        let mut m = RateMeter::default();
        assert_eq!(m.rate_hz(0.0), 0.0);
        // 20 Hz for 3 s.
        for k in 0..60 {
            m.tick(k as f64 * 0.05);
        }
        assert!((m.rate_hz(2.95) - 20.0).abs() < 1e-9, "{}", m.rate_hz(2.95));
        // Half a second without: half the count; two seconds without: nothing.
        assert!((m.rate_hz(3.45) - 10.0).abs() < 1e-9, "{}", m.rate_hz(3.45));
        assert_eq!(m.rate_hz(5.0), 0.0);
        // The window holds a second of events, not the whole history.
        assert!(m.times_s.len() <= 21, "{}", m.times_s.len());
    }

    #[test]
    fn commanded_attitude_from_the_mavlink_setpoint() {
        let r = rotation_from_euler(0.1, -0.05, 0.3);
        let sp = MavAttitudeSetpoint {
            q_ned_frd: crate::frames::q_ned_frd(&r),
            body_rates_frd_rad_s: [0.0; 3],
            thrust_normalized: 0.42,
            type_mask: 0,
        };
        let c = CommandedSetpoint::from_mav(1.5, &sp).unwrap();
        assert_eq!(c.t_s, 1.5);
        for (got, want) in c.attitude_rad.iter().zip([0.1, -0.05, 0.3]) {
            assert!((got - want).abs() < 1e-6, "{:?}", c.attitude_rad);
        }
        assert!((c.thrust - 0.42).abs() < 1e-7);
        let bad = MavAttitudeSetpoint {
            q_ned_frd: [0.0; 4],
            ..sp
        };
        assert_eq!(CommandedSetpoint::from_mav(0.0, &bad), None);
    }

    #[test]
    fn strides_keep_at_most_max_points_with_the_last() {
        for total in [0usize, 1, 2, 3, 10, 99, 100, 101, 2600, 72_001] {
            for max in [1usize, 2, 3, 10, 100, 2000] {
                let k = stride_for(total, max);
                assert!(k >= 1);
                let kept = if total == 0 {
                    0
                } else {
                    let every = (total - 1) / k + 1;
                    every + usize::from((total - 1) % k != 0)
                };
                assert!(
                    kept <= max.max(2),
                    "total {total} max {max}: stride {k} keeps {kept}"
                );
                if total <= max {
                    assert_eq!(k, 1, "total {total} max {max}");
                }
            }
        }
    }

    #[test]
    fn write_read_decimate_and_skip_a_torn_line() {
        let dir = tempfile::tempdir().unwrap();
        let files = MissionFiles {
            tlog: dir.path().join("m.tlog"),
            track: dir.path().join("sub").join(format!("m{TRACK_SUFFIX}")),
        };
        let mut w = TrackWriter::create(&files.track).unwrap();
        for k in 0..101 {
            w.append(&sample(k as f64 * 0.05)).unwrap();
        }
        assert_eq!(w.records(), 101);
        drop(w);
        let all = read_track(&files.track, 5000).unwrap();
        assert_eq!((all.total, all.stride, all.skipped), (101, 1, 0));
        assert_eq!(all.records[37], sample(37.0 * 0.05));
        let some = read_track(&files.track, 11).unwrap();
        assert_eq!(some.stride, 10);
        assert_eq!(some.records.len(), 11);
        assert_eq!(some.records[1].step.t_s, sample(0.5).step.t_s);
        assert_eq!(some.records.last().unwrap().step.t_s, 100.0 * 0.05);
        // A crash mid-write leaves half a line: it is skipped, the rest reads.
        let mut f = OpenOptions::new().append(true).open(&files.track).unwrap();
        f.write_all(b"{\"t_s\": 5.05, \"pha").unwrap();
        let torn = read_track(&files.track, 5000).unwrap();
        assert_eq!((torn.total, torn.skipped), (101, 1));
        assert_eq!(torn.records.len(), 101);
    }

    #[test]
    fn mission_files_live_under_the_data_dir() {
        let mut c = Config::default();
        c.api.data_dir = "/var/skyhook".into();
        c.mission.tlog_dir = "logs".into();
        let f = MissionFiles::of(&c, "msn_01/../x");
        assert_eq!(f.tlog, Path::new("/var/skyhook/logs/msn_01____x.tlog"));
        assert_eq!(
            f.track,
            Path::new("/var/skyhook/logs/msn_01____x.track.jsonl")
        );
        c.mission.tlog_dir = "/elsewhere".into();
        assert_eq!(
            MissionFiles::of(&c, "a").tlog,
            Path::new("/elsewhere/a.tlog")
        );
    }
}
