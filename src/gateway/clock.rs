//! Clocks passed into the gateway: the logic never reads the wall clock itself, so the same
//! code runs in real time over UDP and on the simulator's virtual clock in tests.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A source of time.
pub trait Clock: Send + Sync {
    /// Seconds since this clock's start (monotonic).
    fn now_s(&self) -> f64;
    /// Microseconds since the Unix epoch at `now_s()` (for tlogs and logs).
    fn unix_us(&self) -> u64;
}

/// The machine's monotonic clock, anchored to the wall time at its creation.
#[derive(Debug, Clone)]
pub struct WallClock {
    start: Instant,
    start_unix_us: u64,
}

impl WallClock {
    /// Starts now.
    pub fn new() -> WallClock {
        WallClock {
            start: Instant::now(),
            start_unix_us: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_micros() as u64)
                .unwrap_or(0),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn unix_us(&self) -> u64 {
        self.start_unix_us + self.start.elapsed().as_micros() as u64
    }
}

/// A virtual clock advanced by hand (lockstep simulation and tests). Cloning shares the time.
#[derive(Debug, Clone)]
pub struct ManualClock {
    nanos: Arc<AtomicU64>,
    epoch_unix_us: u64,
}

impl ManualClock {
    /// A clock at 0 s whose epoch is `epoch_unix_us` microseconds after 1970.
    pub fn new(epoch_unix_us: u64) -> ManualClock {
        ManualClock {
            nanos: Arc::new(AtomicU64::new(0)),
            epoch_unix_us,
        }
    }

    /// Advances the clock by `dt_s` seconds (ignored when negative or not finite).
    pub fn advance(&self, dt_s: f64) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.nanos
                .fetch_add((dt_s * 1e9).round() as u64, Ordering::SeqCst);
        }
    }

    /// Sets the clock to `t_s` seconds, if that is not in its past.
    pub fn set(&self, t_s: f64) {
        if t_s.is_finite() && t_s >= 0.0 {
            self.nanos
                .fetch_max((t_s * 1e9).round() as u64, Ordering::SeqCst);
        }
    }
}

impl Clock for ManualClock {
    fn now_s(&self) -> f64 {
        self.nanos.load(Ordering::SeqCst) as f64 * 1e-9
    }

    fn unix_us(&self) -> u64 {
        self.epoch_unix_us + self.nanos.load(Ordering::SeqCst) / 1000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_only_moves_forward() {
        let c = ManualClock::new(1_000_000);
        let shared = c.clone();
        c.advance(0.5);
        assert!((shared.now_s() - 0.5).abs() < 1e-12);
        c.set(0.25);
        assert!((c.now_s() - 0.5).abs() < 1e-12);
        c.advance(-1.0);
        c.advance(f64::NAN);
        assert!((c.now_s() - 0.5).abs() < 1e-12);
        assert_eq!(c.unix_us(), 1_500_000);
    }

    #[test]
    fn wall_clock_is_monotonic() {
        let c = WallClock::new();
        let a = c.now_s();
        let b = c.now_s();
        assert!(b >= a);
        assert!(c.unix_us() > 1_600_000_000_000_000);
    }
}
