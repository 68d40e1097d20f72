//! A fixed-capacity history of state-sized vectors, for multistep schemes.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::Scalar;

/// The last `capacity` vectors of dimension `dim` (states `ψ_n` or rates `φ_n`), newest
/// first. Storage is allocated once in [`History::new`]; [`push`](History::push) overwrites
/// the oldest entry and never allocates.
///
/// ```
/// use vislink_core::History;
/// let mut h = History::new(3, 2);
/// h.push(&[1.0, 1.0]);
/// h.push(&[2.0, 2.0]);
/// assert_eq!(h.len(), 2);
/// assert_eq!(h.get(0), Some(&[2.0, 2.0][..])); // newest
/// assert_eq!(h.get(1), Some(&[1.0, 1.0][..]));
/// h.push(&[3.0, 3.0]);
/// h.push(&[4.0, 4.0]); // overwrites [1, 1]
/// assert_eq!(h.get(2), Some(&[2.0, 2.0][..]));
/// assert_eq!(h.get(3), None);
/// ```
#[derive(Debug, Clone)]
pub struct History<T: Scalar = f64> {
    data: Vec<T>,
    dim: usize,
    capacity: usize,
    /// Slot of the newest entry.
    head: usize,
    len: usize,
}

impl<T: Scalar> History<T> {
    /// An empty history of `capacity` vectors of length `dim`.
    pub fn new(capacity: usize, dim: usize) -> Self {
        History {
            data: vec![T::zero(); capacity * dim],
            dim,
            capacity,
            head: 0,
            len: 0,
        }
    }

    /// Number of stored vectors.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no vector is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of stored vectors.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Length of each vector.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Forgets every entry (keeps the storage).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends a copy of `values` as the newest entry, dropping the oldest when full.
    ///
    /// # Panics
    /// Never on a correctly sized input; a `values` of another length is a programming error
    /// of the scheme and panics.
    pub fn push(&mut self, values: &[T]) {
        self.push_slot().copy_from_slice(values);
    }

    /// Makes room for a new newest entry and returns it to be written in place.
    pub fn push_slot(&mut self) -> &mut [T] {
        if self.capacity == 0 {
            return &mut [];
        }
        self.head = if self.len == 0 {
            0
        } else {
            (self.head + 1) % self.capacity
        };
        self.len = (self.len + 1).min(self.capacity);
        let start = self.head * self.dim;
        &mut self.data[start..start + self.dim]
    }

    /// The entry `age` steps old (0 = newest), if stored.
    pub fn get(&self, age: usize) -> Option<&[T]> {
        if age >= self.len {
            return None;
        }
        let slot = (self.head + self.capacity - age) % self.capacity;
        let start = slot * self.dim;
        Some(&self.data[start..start + self.dim])
    }

    /// The storage slot (`0 .. capacity`, an index into [`slots_mut`](History::slots_mut))
    /// that will hold the entry `age` steps old after `pushes` more pushes, if it will be
    /// stored: for a scheme that writes several future entries in place, piece by piece,
    /// then records them with [`advance`](History::advance).
    ///
    /// ```
    /// use vislink_core::History;
    /// let mut h = History::new(3, 1);
    /// h.push(&[1.0]);
    /// let (newest, previous) = (h.slot_after(2, 0).unwrap(), h.slot_after(2, 1).unwrap());
    /// let mut slots: Vec<&mut [f64]> = h.slots_mut().collect();
    /// slots[previous][0] = 2.0;
    /// slots[newest][0] = 3.0;
    /// h.advance(2);
    /// assert_eq!((h.get(0), h.get(1), h.get(2)), (Some(&[3.0][..]), Some(&[2.0][..]), Some(&[1.0][..])));
    /// assert_eq!(h.slot_after(0, 3), None);
    /// ```
    pub fn slot_after(&self, pushes: usize, age: usize) -> Option<usize> {
        if self.capacity == 0 {
            return None;
        }
        let (head, len) = match (pushes, self.len) {
            (0, _) => (self.head, self.len),
            (p, 0) => ((p - 1) % self.capacity, p.min(self.capacity)),
            (p, len) => (
                (self.head + p) % self.capacity,
                (len + p).min(self.capacity),
            ),
        };
        (age < len).then(|| (head + self.capacity - age % self.capacity) % self.capacity)
    }

    /// The storage slot by slot (`capacity` slices of length `dim`), to write entries in
    /// place (see [`slot_after`](History::slot_after)).
    pub fn slots_mut(&mut self) -> core::slice::ChunksExactMut<'_, T> {
        self.data.chunks_exact_mut(self.dim.max(1))
    }

    /// Records `pushes` pushes whose entries the caller wrote in place, in the slots
    /// [`slot_after`](History::slot_after) named: the same state as that many
    /// [`push_slot`](History::push_slot)s.
    pub fn advance(&mut self, pushes: usize) {
        if self.capacity == 0 || pushes == 0 {
            return;
        }
        self.head = if self.len == 0 {
            (pushes - 1) % self.capacity
        } else {
            (self.head + pushes) % self.capacity
        };
        self.len = (self.len + pushes).min(self.capacity);
    }

    /// Mutable access to the entry `age` steps old (0 = newest), if stored.
    pub fn get_mut(&mut self, age: usize) -> Option<&mut [T]> {
        if age >= self.len {
            return None;
        }
        let slot = (self.head + self.capacity - age) % self.capacity;
        let start = slot * self.dim;
        Some(&mut self.data[start..start + self.dim])
    }
}

#[cfg(test)]
mod tests {
    use super::History;

    /// Writing future entries in the slots `slot_after` names, then `advance`, leaves the
    /// history exactly as the same pushes would: every capacity, fill and push count.
    #[test]
    fn slots_written_in_place_then_advanced_equal_pushes() {
        for capacity in 1..=5 {
            for filled in 0..=capacity + 1 {
                for pushes in 0..=2 * capacity + 1 {
                    let mut pushed = History::new(capacity, 2);
                    let mut placed = History::new(capacity, 2);
                    for k in 0..filled {
                        pushed.push(&[k as f64, -(k as f64)]);
                        placed.push(&[k as f64, -(k as f64)]);
                    }
                    for k in 0..pushes {
                        pushed.push(&[100.0 + k as f64, 0.5]);
                    }
                    // Entry k of the future pushes is `pushes − 1 − k` steps old at the end.
                    let slots: Vec<Option<usize>> = (0..pushes)
                        .map(|k| placed.slot_after(pushes, pushes - 1 - k))
                        .collect();
                    {
                        let mut storage: Vec<&mut [f64]> = placed.slots_mut().collect();
                        for (k, slot) in slots.iter().enumerate() {
                            if let Some(slot) = slot {
                                storage[*slot].copy_from_slice(&[100.0 + k as f64, 0.5]);
                            }
                        }
                    }
                    placed.advance(pushes);
                    assert_eq!(placed.len(), pushed.len(), "{capacity} {filled} {pushes}");
                    for age in 0..=capacity {
                        assert_eq!(
                            placed.get(age),
                            pushed.get(age),
                            "capacity {capacity}, filled {filled}, pushes {pushes}, age {age}"
                        );
                    }
                }
            }
        }
    }
}
