//! [`LatestSlot`]: a one-value mailbox for state that only matters in its newest version
//! (the deformation, the camera, the last frame's depth). A writer never blocks on a slow
//! reader and a reader never sees a stale value twice as new: each value carries a
//! version.

use std::sync::{Arc, Mutex, PoisonError};

/// The newest value written, shared between threads (clones share the slot).
#[derive(Debug)]
pub struct LatestSlot<T> {
    inner: Arc<Mutex<(u64, Option<Arc<T>>)>>,
}

impl<T> Clone for LatestSlot<T> {
    fn clone(&self) -> Self {
        LatestSlot { inner: Arc::clone(&self.inner) }
    }
}

impl<T> Default for LatestSlot<T> {
    fn default() -> Self {
        LatestSlot { inner: Arc::new(Mutex::new((0, None))) }
    }
}

impl<T> LatestSlot<T> {
    /// An empty slot.
    pub fn new() -> Self {
        Self::default()
    }

    /// Replaces the value (versions count up from 1).
    pub fn publish(&self, value: T) {
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        g.0 += 1;
        g.1 = Some(Arc::new(value));
    }

    /// The newest value and its version, if any was written.
    pub fn latest(&self) -> Option<(u64, Arc<T>)> {
        let g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        g.1.as_ref().map(|v| (g.0, Arc::clone(v)))
    }

    /// The newest value if it is newer than version `seen`.
    pub fn newer_than(&self, seen: u64) -> Option<(u64, Arc<T>)> {
        self.latest().filter(|(v, _)| *v > seen)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_see_only_the_newest_and_only_once_as_new() {
        let slot = LatestSlot::new();
        assert!(slot.latest().is_none());
        let writer = slot.clone();
        let t = std::thread::spawn(move || {
            for k in 0..1000u32 {
                writer.publish(k);
            }
        });
        let _ = t.join();
        let (v, x) = slot.latest().unwrap_or_else(|| panic!("empty"));
        assert_eq!((v, *x), (1000, 999));
        assert!(slot.newer_than(v).is_none());
        slot.publish(7);
        assert_eq!(slot.newer_than(v).map(|(_, x)| *x), Some(7));
    }
}
