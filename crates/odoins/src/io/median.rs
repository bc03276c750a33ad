//! The exact median of a stream of positive intervals, in memory bounded
//! independently of the stream's length.
//!
//! The first pass counts the distinct values exactly in a fixed table of
//! [`MEDIAN_DISTINCT_CAP`] entries: timestamps written from a clock (or by `odoins
//! simulate`) differ by a few hundred distinct `f64`s at most, so that pass is the only
//! one. Past the cap the table turns into a histogram of the top 16 bits of the values'
//! bit patterns (positive `f64`s order like their bits), and further passes over the
//! intervals narrow the bucket holding each middle rank by 16 bits at a time, until it
//! holds at most [`MEDIAN_COLLECT_CAP`] values, which one last pass collects and sorts.
//! That is at most five extra passes (three for the jittery logs of the tests), and the
//! result is exactly the median a full sort would give.
//!
//! Memory: the table (`2 × MEDIAN_DISTINCT_CAP` slots of 16 bytes, 128 KiB), then per
//! middle rank at most one histogram of 2^16 counts (512 KiB) or `MEDIAN_COLLECT_CAP`
//! values (256 KiB).

use super::IoError;

/// Distinct interval values the first pass of the median counts exactly.
///
/// The nominal interval is the exact median of the intervals, found in memory bounded
/// independently of the log's length: the first pass counts distinct values in a
/// table of this many entries (timestamps from a clock, or from `odoins simulate`,
/// differ by a few dozen distinct `f64`s, so that pass is the only one). Past the cap
/// the table becomes a histogram of the top 16 bits of the values' bit patterns
/// (positive `f64`s order like their bits), and passes over the time column narrow the
/// bucket holding each middle rank by 16 bits at a time until it holds at most
/// [`MEDIAN_COLLECT_CAP`] values, which one pass collects and sorts: at most five
/// extra passes, and exactly the median a full sort gives. Memory: 128 KiB for the
/// table, then per middle rank a 512 KiB histogram or 256 KiB of collected values.
pub const MEDIAN_DISTINCT_CAP: usize = 4096;
/// A histogram bucket of the median's narrowing with at most this many values is
/// collected and sorted (see [`MEDIAN_DISTINCT_CAP`]).
pub const MEDIAN_COLLECT_CAP: usize = 1 << 15;

const SLOTS: usize = 2 * MEDIAN_DISTINCT_CAP;
const DIGIT_BITS: u32 = 16;
const BUCKETS: usize = 1 << DIGIT_BITS;

/// Accumulates intervals (strictly positive `f64`s) for [`IntervalMedian::finish`].
pub(super) struct IntervalMedian {
    /// Open addressing by bit pattern; key 0 (`+0.0`, never pushed) marks a free slot.
    slots: Vec<(u64, u64)>,
    len: usize,
    /// After overflow: counts by the top 16 bits.
    hist0: Option<Vec<u64>>,
    count: u64,
}

fn slot(key: u64) -> usize {
    // Fibonacci hashing: the high bits of the product mix all bits of the key.
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - SLOTS.trailing_zeros())) as usize
}

/// Which values one narrowing pass looks at for one middle rank.
#[derive(Clone, Copy)]
struct Narrow {
    /// The top `bits` bits of the values still in the running.
    prefix: u64,
    bits: u32,
    /// The rank sought among them, and how many there are.
    rank: u64,
    count: u64,
    value: Option<u64>,
}

impl Narrow {
    fn matches(&self, key: u64) -> bool {
        self.bits == 0 || key >> (64 - self.bits) == self.prefix
    }

    /// Descends into the histogram bucket holding `rank`.
    fn descend(&mut self, hist: &[u64]) -> Option<()> {
        let mut below = 0u64;
        for (digit, &c) in hist.iter().enumerate() {
            if self.rank < below + c {
                self.prefix = (self.prefix << DIGIT_BITS) | digit as u64;
                self.bits += DIGIT_BITS;
                self.rank -= below;
                self.count = c;
                if self.bits == 64 {
                    self.value = Some(self.prefix);
                }
                return Some(());
            }
            below += c;
        }
        None
    }
}

impl IntervalMedian {
    pub(super) fn new() -> Self {
        Self {
            slots: vec![(0, 0); SLOTS],
            len: 0,
            hist0: None,
            count: 0,
        }
    }

    /// Counts one interval (`d > 0`).
    #[inline]
    pub(super) fn push(&mut self, d: f64) {
        debug_assert!(
            d > 0.0,
            "intervals of strictly increasing times are positive"
        );
        let key = d.to_bits();
        self.count += 1;
        if let Some(h) = &mut self.hist0 {
            h[(key >> (64 - DIGIT_BITS)) as usize] += 1;
            return;
        }
        let mut i = slot(key);
        loop {
            let s = &mut self.slots[i];
            if s.0 == key {
                s.1 += 1;
                return;
            }
            if s.0 == 0 {
                if self.len < MEDIAN_DISTINCT_CAP {
                    *s = (key, 1);
                    self.len += 1;
                } else {
                    self.overflow(key);
                }
                return;
            }
            i = (i + 1) & (SLOTS - 1);
        }
    }

    fn overflow(&mut self, key: u64) {
        let mut h = vec![0u64; BUCKETS];
        for &(k, c) in self.slots.iter().filter(|s| s.0 != 0) {
            h[(k >> (64 - DIGIT_BITS)) as usize] += c;
        }
        h[(key >> (64 - DIGIT_BITS)) as usize] += 1;
        self.slots = Vec::new();
        self.hist0 = Some(h);
    }

    /// Whether the distinct values overflowed the table (so `finish` re-reads).
    #[cfg(test)]
    pub(super) fn overflowed(&self) -> bool {
        self.hist0.is_some()
    }

    /// The median (mean of the two middle values for an even count), or `None` when
    /// nothing was pushed. `repass` must feed the same intervals again, in any order;
    /// it is called only after an overflow. A stream that changed between passes gives
    /// [`IoError::Changed`] naming `path`.
    pub(super) fn finish(
        self,
        path: &str,
        mut repass: impl FnMut(&mut dyn FnMut(f64)) -> Result<(), IoError>,
    ) -> Result<Option<f64>, IoError> {
        let m = self.count;
        if m == 0 {
            return Ok(None);
        }
        let ranks: &[u64] = if m % 2 == 1 {
            &[m / 2]
        } else {
            &[m / 2 - 1, m / 2]
        };
        let changed = || IoError::Changed {
            path: path.to_owned(),
        };
        let mut keys = [0u64; 2];
        match self.hist0 {
            None => {
                let mut entries: Vec<(u64, u64)> =
                    self.slots.into_iter().filter(|s| s.0 != 0).collect();
                entries.sort_unstable_by_key(|e| e.0);
                for (slot, &r) in keys.iter_mut().zip(ranks) {
                    let mut below = 0u64;
                    for &(k, c) in &entries {
                        if r < below + c {
                            *slot = k;
                            break;
                        }
                        below += c;
                    }
                }
            }
            Some(h0) => {
                let mut narrow: Vec<Narrow> = Vec::with_capacity(2);
                for &r in ranks {
                    let mut n = Narrow {
                        prefix: 0,
                        bits: 0,
                        rank: r,
                        count: m,
                        value: None,
                    };
                    n.descend(&h0).ok_or_else(changed)?;
                    narrow.push(n);
                }
                drop(h0);
                while narrow.iter().any(|n| n.value.is_none()) {
                    // Per rank: collect the few values left, or histogram the next digit.
                    let mut collect: Vec<Option<Vec<u64>>> = Vec::new();
                    let mut hist: Vec<Option<Vec<u64>>> = Vec::new();
                    for n in &narrow {
                        let open = n.value.is_none();
                        let few = n.count <= MEDIAN_COLLECT_CAP as u64;
                        collect.push((open && few).then(|| Vec::with_capacity(n.count as usize)));
                        hist.push((open && !few).then(|| vec![0u64; BUCKETS]));
                    }
                    repass(&mut |d: f64| {
                        let key = d.to_bits();
                        for (i, n) in narrow.iter().enumerate() {
                            if !n.matches(key) {
                                continue;
                            }
                            if let Some(c) = &mut collect[i] {
                                if c.len() < MEDIAN_COLLECT_CAP {
                                    c.push(key);
                                }
                            } else if let Some(h) = &mut hist[i] {
                                let digit = (key >> (64 - DIGIT_BITS - n.bits)) as usize;
                                h[digit & (BUCKETS - 1)] += 1;
                            }
                        }
                    })?;
                    for (i, n) in narrow.iter_mut().enumerate() {
                        if let Some(mut c) = collect[i].take() {
                            if c.len() as u64 != n.count {
                                return Err(changed());
                            }
                            c.sort_unstable();
                            let k = *c.get(n.rank as usize).ok_or_else(changed)?;
                            n.value = Some(k);
                        } else if let Some(h) = hist[i].take() {
                            n.descend(&h).ok_or_else(changed)?;
                        }
                    }
                }
                for (slot, n) in keys.iter_mut().zip(&narrow) {
                    *slot = n.value.expect("the loop ends when every rank is resolved");
                }
            }
        }
        let (a, b) = (f64::from_bits(keys[0]), f64::from_bits(keys[1]));
        Ok(Some(if ranks.len() == 1 { a } else { 0.5 * (a + b) }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    }

    fn streamed(v: &[f64]) -> (f64, bool, usize) {
        let mut m = IntervalMedian::new();
        for &d in v {
            m.push(d);
        }
        let overflowed = m.overflowed();
        let mut passes = 0;
        let med = m
            .finish("x", |f| {
                passes += 1;
                v.iter().for_each(|&d| f(d));
                Ok(())
            })
            .expect("same stream")
            .expect("non-empty");
        (med, overflowed, passes)
    }

    #[test]
    fn few_distinct_values_need_no_second_pass() {
        let v: Vec<f64> = (1..=60_001)
            .map(|k| k as f64 / 100.0 - (k - 1) as f64 / 100.0)
            .collect();
        let (med, overflowed, passes) = streamed(&v);
        assert!(!overflowed && passes == 0);
        assert_eq!(med.to_bits(), sorted_median(v).to_bits());
    }

    #[test]
    fn many_distinct_values_are_narrowed_to_the_exact_median() {
        // A deterministic jittery sequence, odd and even counts, and heavy ties.
        for n in [9_999usize, 10_000, 100_001, 200_000] {
            let v: Vec<f64> = (0..n)
                .map(|i| {
                    let x = (i as f64 * 1.618_033_988_749_895).fract();
                    if i % 3 == 0 {
                        0.012
                    } else {
                        0.012 + 0.003 * (x - 0.5)
                    }
                })
                .collect();
            let (med, overflowed, passes) = streamed(&v);
            assert!(overflowed, "n {n}");
            assert!(passes <= 3, "n {n}: {passes} passes");
            assert_eq!(med.to_bits(), sorted_median(v).to_bits(), "n {n}");
        }
        // Values spread over many binades (outliers, gaps).
        let v: Vec<f64> = (0..50_001)
            .map(|i| 1e-3 * (1.0 + (i % 9973) as f64) * if i % 11 == 0 { 1e6 } else { 1.0 })
            .collect();
        let (med, _, _) = streamed(&v);
        assert_eq!(med.to_bits(), sorted_median(v).to_bits());
    }

    #[test]
    fn a_stream_that_changes_between_passes_is_an_error() {
        let mut m = IntervalMedian::new();
        for i in 0..10_000 {
            m.push(1.0 + i as f64 * 1e-9);
        }
        let r = m.finish("imu.csv", |f| {
            f(1.0);
            Ok(())
        });
        assert!(matches!(r, Err(IoError::Changed { .. })), "{r:?}");
    }
}
