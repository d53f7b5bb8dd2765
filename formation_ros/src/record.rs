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
///
/// Constant memory once full: an item is offered by reference and copied with
/// [`Clone::clone_from`] into the storage of one dropped earlier, so after the first `cap`
/// items no item is allocated again (for an item whose `clone_from` reuses its buffers, as
/// [`StepRecord`]'s does). Dropping and allocating records of a few kB at every halving
/// instead let plant_sim's resident memory creep up for minutes (README, "Soak").
#[derive(Debug, Clone)]
pub struct Thinned<T> {
    items: Vec<T>,
    /// Items dropped from `items`, kept for their storage.
    spare: Vec<T>,
    last: Option<T>,
    stride: u64,
    seen: u64,
    cap: usize,
}

impl<T: Clone> Thinned<T> {
    /// At most `cap` (>= 2) items kept, plus the newest.
    pub fn new(cap: usize) -> Self {
        let cap = cap.max(2);
        Thinned {
            items: Vec::with_capacity(cap),
            spare: Vec::with_capacity(cap / 2 + 1),
            last: None,
            stride: 1,
            seen: 0,
            cap,
        }
    }

    /// A copy of `item` in reused storage when there is some.
    fn copy(spare: &mut Vec<T>, item: &T) -> T {
        match spare.pop() {
            Some(mut slot) => {
                slot.clone_from(item);
                slot
            }
            None => item.clone(),
        }
    }

    /// Offers the next item.
    pub fn push(&mut self, item: &T) {
        if self.seen.is_multiple_of(self.stride) {
            if let Some(l) = self.last.take() {
                self.spare.push(l);
            }
            let slot = Self::copy(&mut self.spare, item);
            self.items.push(slot);
            if self.items.len() >= self.cap {
                // keep the even positions, in place: position 2i is untouched before swap i
                let keep = self.items.len().div_ceil(2);
                for i in 1..keep {
                    self.items.swap(i, 2 * i);
                }
                self.spare.extend(self.items.drain(keep..));
                self.stride *= 2;
            }
        } else {
            match &mut self.last {
                Some(l) => l.clone_from(item),
                None => self.last = Some(Self::copy(&mut self.spare, item)),
            }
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
            t.push(&k);
        }
        assert_eq!(t.into_vec(), (0..9).collect::<Vec<_>>());
    }

    #[test]
    fn long_sequences_stay_bounded_evenly_spaced_and_end_at_the_newest() {
        let mut t = Thinned::new(100);
        for k in 0..100_000u64 {
            t.push(&k);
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

    /// Counts fresh copies (`clone`) apart from copies into existing storage (`clone_from`).
    #[derive(Debug)]
    struct Counted(u64, std::rc::Rc<std::cell::Cell<u64>>);

    impl Clone for Counted {
        fn clone(&self) -> Self {
            self.1.set(self.1.get() + 1);
            Counted(self.0, self.1.clone())
        }
        fn clone_from(&mut self, source: &Self) {
            self.0 = source.0;
        }
    }

    #[test]
    fn once_full_no_item_is_allocated_again() {
        let fresh = std::rc::Rc::new(std::cell::Cell::new(0));
        let mut t = Thinned::new(100);
        let mut after_first_fill = None;
        for k in 0..100_000u64 {
            t.push(&Counted(k, fresh.clone()));
            if k == 200 {
                after_first_fill = Some(fresh.get());
            }
        }
        // the first 100 kept plus the first `last`: every later item reuses one of them
        assert!(fresh.get() <= 101, "{} fresh copies", fresh.get());
        assert_eq!(after_first_fill, Some(fresh.get()));
        let stride = t.stride();
        let v: Vec<u64> = t.into_vec().iter().map(|c| c.0).collect();
        assert_eq!(*v.last().unwrap(), 99_999);
        let body = &v[..v.len() - 1];
        assert_eq!(body[0], 0);
        assert!(body.windows(2).all(|w| w[1] - w[0] == stride));
    }
}
