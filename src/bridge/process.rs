//! The bridge as a process of its own, for `skyhook serve`: started in its own process group
//! (a signal to the station's group, a kill of the station, its crash: none reaches the
//! bridge), found again by the next station, stopped only when nothing flies.
//!
//! The running bridge holds an exclusive lock on `<api.data_dir>/bridge.lock` and has written
//! its process id into it ([`BridgeLock`]). The lock is the truth: the kernel releases it when
//! the process ends, however it ends, so a stale file never reads as a running bridge and a
//! second bridge cannot start beside the first. [`probe`] tells whether one runs; [`ensure`]
//! re-attaches to it or starts one and waits until it holds the lock; [`BridgeProcess::stop`]
//! sends it SIGTERM and waits for the lock to be released.

use crate::gateway::registry::{LinkState, VehicleState};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The lock and process-id file, in `api.data_dir`.
pub const LOCK_FILE: &str = "bridge.lock";

/// The bridge's output when `skyhook serve` starts it, in `api.data_dir` (appended).
pub const LOG_FILE: &str = "bridge.log";

/// How often [`ensure`] and [`BridgeProcess::stop`] look at the lock (s).
const PROBE_PERIOD: Duration = Duration::from_millis(20);

/// What went wrong with the bridge process.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A file in the data directory could not be used.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Another bridge holds the lock.
    #[error("a vision bridge already runs (process {pid:?}, lock {path})")]
    AlreadyRunning {
        /// Its process id, if it has written it yet.
        pid: Option<u32>,
        /// The lock file.
        path: PathBuf,
    },
    /// The bridge could not be started.
    #[error("starting the vision bridge ({program}): {source}")]
    Spawn {
        /// The program.
        program: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The started bridge exited before it held its lock.
    #[error("the vision bridge exited ({status}) before it started; its log {log}: {tail}")]
    Exited {
        /// How it exited.
        status: std::process::ExitStatus,
        /// Its log file.
        log: PathBuf,
        /// The log's last lines.
        tail: String,
    },
    /// The bridge did not take its lock, or did not release it after SIGTERM, in time.
    #[error("the vision bridge did not {what} within {timeout_s} s")]
    Timeout {
        /// What it did not do.
        what: &'static str,
        /// The wait (s).
        timeout_s: f64,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> ProcessError + '_ {
    move |source| ProcessError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The running bridge's hold on its lock file: released when dropped or when the process ends.
#[derive(Debug)]
pub struct BridgeLock {
    _file: File,
    path: PathBuf,
}

impl BridgeLock {
    /// Takes the lock in `data_dir` (created if missing) and writes this process's id into it;
    /// [`ProcessError::AlreadyRunning`] when another bridge holds it.
    pub fn acquire(data_dir: &Path) -> Result<BridgeLock, ProcessError> {
        std::fs::create_dir_all(data_dir).map_err(io_error(data_dir))?;
        let path = data_dir.join(LOCK_FILE);
        let mut file = open_lock(&path)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(ProcessError::AlreadyRunning {
                    pid: read_pid(&mut file),
                    path,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io_error(&path)(e)),
        }
        let pid = std::process::id();
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(|_| ()))
            .and_then(|()| writeln!(file, "{pid}"))
            .and_then(|()| file.sync_all())
            .map_err(io_error(&path))?;
        Ok(BridgeLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn open_lock(path: &Path) -> Result<File, ProcessError> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io_error(path))
}

fn read_pid(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.seek(SeekFrom::Start(0)).ok()?;
    file.read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

/// Whether a bridge runs for a data directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Probe {
    /// Nobody holds the lock.
    NotRunning,
    /// A bridge holds the lock; its process id once it has written it.
    Running {
        /// The process id.
        pid: Option<u32>,
    },
}

/// Whether a bridge holds the lock in `data_dir`.
pub fn probe(data_dir: &Path) -> Result<Probe, ProcessError> {
    let path = data_dir.join(LOCK_FILE);
    if !path.exists() {
        return Ok(Probe::NotRunning);
    }
    let mut file = open_lock(&path)?;
    match file.try_lock() {
        // Free: nobody runs (the lock is released as `file` closes).
        Ok(()) => Ok(Probe::NotRunning),
        Err(TryLockError::WouldBlock) => Ok(Probe::Running {
            pid: read_pid(&mut file),
        }),
        Err(TryLockError::Error(e)) => Err(io_error(&path)(e)),
    }
}

/// How [`ensure`] found the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attach {
    /// It was started now.
    Started,
    /// It was running already (a station before this one started it, or a service manager).
    Attached,
}

/// Whether a station that stops leaves the vision bridge running: some vehicle may be flying
/// on its vision. `vehicles` is what the station knew of them (`None`: it stopped before it
/// listened to them). A bridge found running ([`Attach::Attached`]) may hold up a team the
/// station has not heard from yet; one started now holds up only vehicles it saw armed.
pub fn keep_running(how: Attach, vehicles: Option<&[VehicleState]>) -> bool {
    let found = how == Attach::Attached;
    match vehicles {
        None => found,
        Some(vehicles) => vehicles
            .iter()
            .any(|v| v.armed || (found && v.link == LinkState::Waiting)),
    }
}

/// The bridge process a station runs beside.
#[derive(Debug)]
pub struct BridgeProcess {
    pid: u32,
    data_dir: PathBuf,
    /// The child, when this process started it (reaped on stop).
    child: Option<Child>,
}

/// Re-attaches to the bridge running for `data_dir`, or starts `program bridge --config
/// <config> --data-dir <data_dir>` in a process group of its own (output appended to
/// [`LOG_FILE`]) and waits up to `timeout` until it holds its lock.
pub fn ensure(
    program: &Path,
    config: &Path,
    data_dir: &Path,
    timeout: Duration,
) -> Result<(BridgeProcess, Attach), ProcessError> {
    let attached = |pid| BridgeProcess {
        pid,
        data_dir: data_dir.to_path_buf(),
        child: None,
    };
    match probe(data_dir)? {
        Probe::Running { pid: Some(pid) } => return Ok((attached(pid), Attach::Attached)),
        // Locked but its pid not written yet: a bridge that is starting, not one to start.
        Probe::Running { pid: None } => {
            return match wait_for_pid(data_dir, None, timeout)? {
                Some(pid) => Ok((attached(pid), Attach::Attached)),
                None => Err(ProcessError::Timeout {
                    what: "write its process id",
                    timeout_s: timeout.as_secs_f64(),
                }),
            };
        }
        Probe::NotRunning => {}
    }
    std::fs::create_dir_all(data_dir).map_err(io_error(data_dir))?;
    let log = data_dir.join(LOG_FILE);
    let out = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)
        .map_err(io_error(&log))?;
    let err = out.try_clone().map_err(io_error(&log))?;
    let mut child = Command::new(program)
        .arg("bridge")
        .arg("--config")
        .arg(config)
        .arg("--data-dir")
        .arg(data_dir)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        // Its own process group: Ctrl-C in the station's terminal, a signal to the station's
        // group, the station's death do not reach it.
        .process_group(0)
        .spawn()
        .map_err(|source| ProcessError::Spawn {
            program: program.to_path_buf(),
            source,
        })?;
    match wait_for_pid(data_dir, Some(&mut child), timeout)? {
        Some(pid) => Ok((
            BridgeProcess {
                pid,
                data_dir: data_dir.to_path_buf(),
                child: Some(child),
            },
            Attach::Started,
        )),
        None => {
            let _ = child.kill();
            let _ = child.wait();
            Err(ProcessError::Timeout {
                what: "take its lock",
                timeout_s: timeout.as_secs_f64(),
            })
        }
    }
}

/// Waits up to `timeout` for a bridge to hold the lock with its pid written; an exit of
/// `child` meanwhile is an error carrying its log.
fn wait_for_pid(
    data_dir: &Path,
    mut child: Option<&mut Child>,
    timeout: Duration,
) -> Result<Option<u32>, ProcessError> {
    let start = Instant::now();
    loop {
        match probe(data_dir)? {
            Probe::Running { pid: Some(pid) } => return Ok(Some(pid)),
            Probe::Running { pid: None } | Probe::NotRunning => {}
        }
        if let Some(c) = child.as_deref_mut()
            && let Ok(Some(status)) = c.try_wait()
        {
            let log = data_dir.join(LOG_FILE);
            return Err(ProcessError::Exited {
                status,
                tail: log_tail(&log),
                log,
            });
        }
        if start.elapsed() >= timeout {
            return Ok(None);
        }
        std::thread::sleep(PROBE_PERIOD);
    }
}

fn log_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(5)..].join(" | ")
}

impl BridgeProcess {
    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.pid
    }

    /// True when this station started it.
    pub fn started_here(&self) -> bool {
        self.child.is_some()
    }

    /// SIGTERM to the bridge, then waits up to `timeout` for its lock to be released.
    pub fn stop(mut self, timeout: Duration) -> Result<(), ProcessError> {
        let pid = libc::pid_t::try_from(self.pid).unwrap_or(libc::pid_t::MAX);
        // SAFETY: kill(2) with a process id and a signal number touches no memory of ours.
        unsafe {
            libc::kill(pid, libc::SIGTERM);
        }
        let start = Instant::now();
        while probe(&self.data_dir)? != Probe::NotRunning {
            if start.elapsed() >= timeout {
                return Err(ProcessError::Timeout {
                    what: "stop after SIGTERM",
                    timeout_s: timeout.as_secs_f64(),
                });
            }
            std::thread::sleep(PROBE_PERIOD);
        }
        if let Some(mut child) = self.child.take() {
            let _ = child.wait();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bridge_keeps_running_while_a_vehicle_may_fly_on_it() {
        let vehicle = |link, armed| {
            let mut v = VehicleState::new(0, 1);
            v.link = link;
            v.armed = armed;
            v
        };
        let disarmed = [vehicle(LinkState::Connected, false)];
        let armed = [
            vehicle(LinkState::Connected, false),
            vehicle(LinkState::Lost, true),
        ];
        let unheard = [
            vehicle(LinkState::Connected, false),
            vehicle(LinkState::Waiting, false),
        ];
        for how in [Attach::Started, Attach::Attached] {
            assert!(!keep_running(how, Some(&disarmed)), "{how:?}");
            assert!(keep_running(how, Some(&armed)), "{how:?}");
        }
        // Not heard from: only a bridge found running may be holding it up.
        assert!(!keep_running(Attach::Started, Some(&unheard)));
        assert!(keep_running(Attach::Attached, Some(&unheard)));
        assert!(!keep_running(Attach::Started, None));
        assert!(keep_running(Attach::Attached, None));
    }

    #[test]
    fn the_lock_tells_a_running_bridge_and_frees_itself_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(probe(dir.path()).unwrap(), Probe::NotRunning);
        let lock = BridgeLock::acquire(dir.path()).unwrap();
        let me = Some(std::process::id());
        assert_eq!(probe(dir.path()).unwrap(), Probe::Running { pid: me });
        match BridgeLock::acquire(dir.path()) {
            Err(ProcessError::AlreadyRunning { pid, .. }) => assert_eq!(pid, me),
            other => panic!("a second bridge got {other:?}"),
        }
        drop(lock);
        // The file stays, with a pid in it, but nobody holds it: not running.
        assert!(dir.path().join(LOCK_FILE).exists());
        assert_eq!(probe(dir.path()).unwrap(), Probe::NotRunning);
        let _again = BridgeLock::acquire(dir.path()).unwrap();
    }

    #[test]
    fn a_bridge_that_exits_at_once_is_an_error_with_its_log() {
        let dir = tempfile::tempdir().unwrap();
        // `false` ignores its arguments and exits 1: a bridge that never takes its lock.
        let err = ensure(
            Path::new("false"),
            Path::new("config.toml"),
            dir.path(),
            Duration::from_secs(10),
        )
        .unwrap_err();
        assert!(matches!(err, ProcessError::Exited { .. }), "{err}");
    }
}
