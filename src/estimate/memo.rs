//! A small direct-mapped memo for the filter's per-row figures that depend only on a
//! window's shape (rung, evaluation position, offset) and the sampling step's bits:
//! on a uniformly sampled log the step takes a handful of values (the rounding of
//! the logged times), so nearly every row finds its figure here instead of
//! re-summing it over the window. A hit returns the value computed for the same
//! key, so the results are bit for bit those without the memo. Fixed size, built
//! once: no allocation per row, and memory bounded by `SLOTS` entries.

/// Number of slots (a power of two).
const SLOTS: usize = 64;

/// Key → value, one entry per slot; a colliding key overwrites the slot.
#[derive(Debug, Clone)]
pub struct Memo<K, V> {
    slots: Box<[Option<(K, V)>]>,
}

impl<K: Copy + PartialEq + std::hash::Hash, V: Copy> Default for Memo<K, V> {
    fn default() -> Self {
        Memo {
            slots: vec![None; SLOTS].into_boxed_slice(),
        }
    }
}

impl<K: Copy + PartialEq + std::hash::Hash, V: Copy> Memo<K, V> {
    /// The value for `key`, computed by `make` on a miss (and kept; a `None` from
    /// `make` is not kept).
    pub fn get_or(&mut self, key: K, make: impl FnOnce() -> Option<V>) -> Option<V> {
        let slot = &mut self.slots[slot_of(&key)];
        if let Some((k, v)) = slot {
            if *k == key {
                return Some(*v);
            }
        }
        let v = make()?;
        *slot = Some((key, v));
        Some(v)
    }
}

/// The slot of a key, from the FxHash of its words (`rustc-hash`, the compiler's own
/// fast hasher: a few integer operations per word, no random state, no allocation). std's SipHash cost as much as
/// the figure it looked up on the 200k-row noisy log (7 % of `auto`). The slot only
/// places a key; a hit still compares the whole key, so the hash's choice never
/// changes a result.
fn slot_of<K: std::hash::Hash>(key: &K) -> usize {
    use std::hash::Hasher;
    let mut h = rustc_hash::FxHasher::default();
    key.hash(&mut h);
    (h.finish() >> (64 - SLOTS.trailing_zeros())) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hit_returns_the_stored_value_and_a_collision_recomputes() {
        let mut m: Memo<(usize, u64), f64> = Memo::default();
        let mut calls = 0;
        for round in 0..3 {
            for k in 0..200usize {
                let v = m.get_or((k, 7), || {
                    calls += 1;
                    Some(k as f64 * 0.5)
                });
                assert_eq!(v, Some(k as f64 * 0.5), "round {round}, key {k}");
            }
        }
        // 200 keys in 64 slots: every key is recomputed at least once per round
        // trip through a full memo, but never returns another key's value.
        assert!(calls >= 200);
        // A key seen last is a hit.
        let before = calls;
        assert_eq!(m.get_or((199, 7), || None), Some(99.5));
        assert_eq!(calls, before);
        // A failed computation is not kept.
        assert_eq!(m.get_or((1000, 1), || None), None);
        assert_eq!(m.get_or((1000, 1), || Some(2.0)), Some(2.0));
    }
}
