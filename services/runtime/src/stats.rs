//! A fixed-size latency histogram (1 µs bins up to 20 ms, one overflow bin): recording is an
//! array increment, no allocation after construction. Percentiles, merge and a plain-text form
//! (for a process to hand its histogram to a benchmark driver at exit).

/// Bin width (ns).
pub const BIN_NS: u64 = 1_000;
/// Number of regular bins (20 ms).
pub const BINS: usize = 20_000;

/// Latency histogram.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Histogram {
    bins: Box<[u64]>,
    overflow: u64,
    count: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    pub fn new() -> Self {
        Self { bins: vec![0; BINS].into_boxed_slice(), overflow: 0, count: 0, max_ns: 0, sum_ns: 0 }
    }

    /// Record one latency.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let b = (ns / BIN_NS) as usize;
        if b < BINS {
            self.bins[b] += 1;
        } else {
            self.overflow += 1;
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += u128::from(ns);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    pub fn mean_ns(&self) -> f64 {
        if self.count == 0 { 0.0 } else { self.sum_ns as f64 / self.count as f64 }
    }

    /// The `q`-quantile (0..=1) as the upper edge of its bin (ns); `max` for the overflow bin.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return ((i as u64 + 1) * BIN_NS).min(self.max_ns.max(i as u64 * BIN_NS));
            }
        }
        self.max_ns
    }

    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.bins.iter_mut().zip(other.bins.iter()) {
            *a += b;
        }
        self.overflow += other.overflow;
        self.count += other.count;
        self.max_ns = self.max_ns.max(other.max_ns);
        self.sum_ns += other.sum_ns;
    }

    /// Text form: `count max_ns sum_ns overflow` then `bin count` lines for non-empty bins.
    pub fn to_text(&self) -> String {
        let mut s = format!("{} {} {} {}\n", self.count, self.max_ns, self.sum_ns, self.overflow);
        for (i, &n) in self.bins.iter().enumerate() {
            if n > 0 {
                s.push_str(&format!("{i} {n}\n"));
            }
        }
        s
    }

    /// Parse [`Histogram::to_text`].
    pub fn from_text(text: &str) -> Option<Self> {
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next()?.split_whitespace().collect();
        if head.len() != 4 {
            return None;
        }
        let mut h = Histogram::new();
        h.count = head[0].parse().ok()?;
        h.max_ns = head[1].parse().ok()?;
        h.sum_ns = head[2].parse().ok()?;
        h.overflow = head[3].parse().ok()?;
        for l in lines {
            let mut it = l.split_whitespace();
            let i: usize = it.next()?.parse().ok()?;
            let n: u64 = it.next()?.parse().ok()?;
            *h.bins.get_mut(i)? = n;
        }
        Some(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = Histogram::new();
        for i in 1..=1000u64 {
            h.record(i * 1000 - 500); // 0.5 µs .. 999.5 µs
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.quantile_ns(0.5), 500_000);
        assert_eq!(h.quantile_ns(0.99), 990_000);
        assert_eq!(h.max_ns(), 999_500);
        assert_eq!(h.quantile_ns(1.0), 999_500);
        h.record(50_000_000);
        assert_eq!(h.quantile_ns(1.0), 50_000_000);
    }

    #[test]
    fn text_round_trip_and_merge() {
        let mut h = Histogram::new();
        for v in [3_000, 3_100, 17_000, 25_000_000] {
            h.record(v);
        }
        let g = Histogram::from_text(&h.to_text()).expect("parses");
        assert_eq!(g, h);
        let mut m = h.clone();
        m.merge(&g);
        assert_eq!(m.count(), 8);
        assert!(Histogram::from_text("garbage").is_none());
    }
}
