//! The running statistics the metrics are made of, a sample at a time, each in constant
//! memory (the centred mean keeps a ring of its window).

use std::collections::VecDeque;

/// The mean of the samples pushed (NaN when none).
#[derive(Default)]
pub(super) struct Mean {
    sum: f64,
    n: u64,
}

impl Mean {
    pub(super) fn push(&mut self, x: f64) {
        self.sum += x;
        self.n += 1;
    }

    pub(super) fn mean(&self) -> f64 {
        self.sum / self.n as f64
    }

    /// The root of the mean: the RMS when the samples pushed are squares.
    pub(super) fn root(&self) -> f64 {
        self.mean().sqrt()
    }

    /// Whether any sample came.
    pub(super) fn is_empty(&self) -> bool {
        self.n == 0
    }
}

/// The largest sample pushed, 0 when none.
#[derive(Default)]
pub(super) struct Max(pub(super) f64);

impl Max {
    pub(super) fn push(&mut self, x: f64) {
        self.0 = self.0.max(x);
    }
}

/// Mean and variance in one pass (Welford).
#[derive(Default)]
pub(super) struct Welford {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    pub(super) fn push(&mut self, x: f64) {
        self.n += 1;
        let delta = x - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta * (x - self.mean);
    }

    pub(super) fn std_dev(&self) -> f64 {
        (self.m2 / self.n as f64).sqrt()
    }
}

/// A signal minus its centred mean over an odd number of samples, a sample at a time: each
/// sample's residual once the window around it is full (the window's first and last halves
/// have none), summed for their mean and spread. A ring of the window is all it keeps.
pub(super) struct Centred {
    ring: VecDeque<f64>,
    len: usize,
    sum: f64,
    residual: Welford,
}

impl Centred {
    /// For a window of `window_s` s at `rate_hz` (rounded to an odd count of samples).
    pub(super) fn new(window_s: f64, rate_hz: f64) -> Self {
        let len = 2 * ((window_s * rate_hz / 2.0).round() as usize) + 1;
        Self {
            ring: VecDeque::with_capacity(len + 1),
            len,
            sum: 0.0,
            residual: Welford::default(),
        }
    }

    pub(super) fn push(&mut self, x: f64) {
        self.ring.push_back(x);
        self.sum += x;
        if self.ring.len() == self.len {
            let centre = self.ring.get(self.len / 2).copied().unwrap_or(f64::NAN);
            let r = centre - self.sum / self.len as f64;
            self.residual.push(r);
            self.sum -= self.ring.pop_front().unwrap_or(0.0);
        }
    }

    /// The residuals' standard deviation (NaN when none).
    pub(super) fn std_dev(&self) -> f64 {
        self.residual.std_dev()
    }

    /// The residuals' mean square: their variance and their mean squared (NaN when none).
    pub(super) fn mean_square(&self) -> f64 {
        self.std_dev().powi(2) + self.residual.mean.powi(2)
    }
}
