//! The run figures of `formation_core::sim` (formation errors, summary; re-exported, so the
//! plant reports exactly what the in-process simulation reports) and the CSV rows of one
//! record.

use formation_core::sim::{SimResult, StepRecord};

pub use formation_core::sim::{formation_errors, max_error, summary};

/// CSV rows of one record in `sim::trajectory_csv`'s format, without the header line (built
/// by `trajectory_csv` itself on a one-record result, so the format cannot drift).
pub fn csv_rows(dof: usize, dt: f64, record: &StepRecord, header: bool) -> String {
    let one = SimResult {
        dof,
        dt,
        edges: Vec::new(),
        records: vec![record.clone()],
        summary: summary(record, record, 0, 0.0),
    };
    let text = formation_core::sim::trajectory_csv(&one);
    if header {
        text
    } else {
        text.split_once('\n')
            .map(|(_, rest)| rest.to_string())
            .unwrap_or_default()
    }
}

/// A bounded, evenly thinned copy of a growing sequence (the records a long run keeps for its
/// figures): every `stride`-th item is kept; when `cap` items are kept, every other one is
/// dropped and the stride doubles, so memory stays below `cap` items however long the run,
/// and the kept items stay evenly spaced. The newest item is always kept as well
/// ([`Thinned::into_vec`]), so a figure ends where the run ended.
#[derive(Debug, Clone)]
pub struct Thinned<T> {
    items: Vec<T>,
    last: Option<T>,
    stride: u64,
    seen: u64,
    cap: usize,
}

impl<T> Thinned<T> {
    /// At most `cap` (>= 2) items kept, plus the newest.
    pub fn new(cap: usize) -> Self {
        Thinned {
            items: Vec::new(),
            last: None,
            stride: 1,
            seen: 0,
            cap: cap.max(2),
        }
    }

    /// Offers the next item.
    pub fn push(&mut self, item: T) {
        if self.seen.is_multiple_of(self.stride) {
            self.items.push(item);
            self.last = None;
            if self.items.len() >= self.cap {
                let mut i = 0;
                self.items.retain(|_| {
                    let keep = i % 2 == 0;
                    i += 1;
                    keep
                });
                self.stride *= 2;
            }
        } else {
            self.last = Some(item);
        }
        self.seen += 1;
    }

    /// Items offered so far.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// Every `stride()`-th item is kept now.
    pub fn stride(&self) -> u64 {
        self.stride
    }

    /// The kept items in order, the newest last.
    pub fn into_vec(self) -> Vec<T> {
        let mut v = self.items;
        v.extend(self.last);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_sequences_are_kept_whole() {
        let mut t = Thinned::new(10);
        for k in 0..9 {
            t.push(k);
        }
        assert_eq!(t.into_vec(), (0..9).collect::<Vec<_>>());
    }

    #[test]
    fn long_sequences_stay_bounded_evenly_spaced_and_end_at_the_newest() {
        let mut t = Thinned::new(100);
        for k in 0..100_000u64 {
            t.push(k);
        }
        let stride = t.stride();
        let v = t.into_vec();
        assert!(v.len() <= 101, "{}", v.len());
        assert!(v.len() >= 50, "{}", v.len());
        assert_eq!(*v.last().unwrap(), 99_999);
        let body = &v[..v.len() - 1];
        assert_eq!(body[0], 0);
        assert!(
            body.windows(2).all(|w| w[1] - w[0] == stride),
            "stride {stride}"
        );
    }
}
