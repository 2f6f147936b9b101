//! The fixed-rate loop's clock: absolute deadlines on CLOCK_MONOTONIC, so that lateness never
//! accumulates, and the statistics of how late each wake-up was.

use std::time::Duration;

/// Sleeps to absolute deadlines one period apart.
pub struct Clock {
    next_ns: i128,
    period_ns: i128,
}

/// How one wake-up went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    /// Time past the deadline at wake-up.
    pub lateness: Duration,
    /// Whole periods that passed without a tick (deadline overruns); they are skipped, not
    /// made up in a burst.
    pub missed: u32,
}

fn now_ns() -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec)
}

impl Clock {
    /// The first deadline is one period from now.
    pub fn start(period: Duration) -> Self {
        let period_ns = period.as_nanos() as i128;
        Self {
            next_ns: now_ns() + period_ns,
            period_ns,
        }
    }

    /// Sleeps until the next deadline, then moves it one period on (past any missed ones).
    pub fn wait(&mut self) -> Wake {
        let deadline = libc::timespec {
            tv_sec: (self.next_ns / 1_000_000_000) as _,
            tv_nsec: (self.next_ns % 1_000_000_000) as _,
        };
        // SAFETY: a valid absolute time; EINTR (Ctrl-C) just ends the sleep early.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &deadline,
                std::ptr::null_mut(),
            )
        };
        let late_ns = (now_ns() - self.next_ns).max(0);
        let missed = (late_ns / self.period_ns) as u32;
        self.next_ns += self.period_ns * (1 + i128::from(missed));
        Wake {
            lateness: Duration::from_nanos(late_ns as u64),
            missed,
        }
    }
}

/// Runs this thread under SCHED_FIFO.
pub fn set_fifo(priority: i32) -> Result<(), String> {
    // SAFETY: sched_param is plain data (glibc has one field, musl more); all zero is valid.
    let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
    param.sched_priority = priority;
    // SAFETY: sched_setscheduler reads the parameter struct it is given.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(format!(
            "SCHED_FIFO refused: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// Wake-up lateness statistics: mean, max and a 1 us histogram for percentiles.
pub struct Jitter {
    count: u64,
    sum_us: f64,
    max_us: f64,
    /// Counts per microsecond of lateness; the last bin holds everything beyond.
    bins: Vec<u64>,
}

impl Default for Jitter {
    fn default() -> Self {
        Self {
            count: 0,
            sum_us: 0.0,
            max_us: 0.0,
            bins: vec![0; 10_001],
        }
    }
}

impl Jitter {
    pub fn add(&mut self, lateness: Duration) {
        let us = lateness.as_secs_f64() * 1e6;
        self.count += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
        let last = self.bins.len().saturating_sub(1);
        if let Some(n) = self.bins.get_mut((us as usize).min(last)) {
            *n += 1;
        }
    }

    pub fn mean_us(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_us / self.count as f64
        }
    }

    pub fn max_us(&self) -> f64 {
        self.max_us
    }

    /// The 99th percentile, to 1 us (the upper edge of its bin).
    pub fn p99_us(&self) -> f64 {
        let target = (self.count as f64 * 0.99).ceil() as u64;
        let mut seen = 0;
        for (us, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= target && seen > 0 {
                return (us + 1) as f64;
            }
        }
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_stay_on_the_grid_and_overruns_are_counted() {
        let period = Duration::from_millis(2);
        let mut clock = Clock::start(period);
        let first = clock.next_ns;
        clock.wait();
        // The next deadline is at most one period ahead, so 7 ms later at least two whole
        // periods have passed beyond it (more on a busy machine, never fewer).
        std::thread::sleep(Duration::from_millis(7));
        let late = clock.wait();
        assert!(
            late.missed >= 2 && late.lateness >= Duration::from_millis(5),
            "{late:?}"
        );
        assert_eq!(
            (clock.next_ns - first) % period.as_nanos() as i128,
            0,
            "off the grid"
        );
    }

    #[test]
    fn percentiles_from_the_histogram() {
        let mut j = Jitter::default();
        for k in 0..1000u64 {
            j.add(Duration::from_micros(if k < 990 { 10 } else { 500 }));
        }
        assert_eq!(j.p99_us(), 11.0);
        assert_eq!(j.max_us(), 500.0);
        assert!((j.mean_us() - (990.0 * 10.0 + 10.0 * 500.0) / 1000.0).abs() < 1e-9);
    }
}
