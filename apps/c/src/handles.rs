//! The registry of live handles: what a C caller holds is a tagged token, never an address,
//! so a freed, doubly freed or made-up handle is found out and refused with an error code
//! instead of being dereferenced.
//!
//! A token is `(serial << 8) | TAG`: the low byte is the magic tag [`TAG`] (odd, so no real
//! pointer to an aligned object carries it), the rest a serial number that is never reused.
//! The registry maps each live token to its estimator; freeing removes it. A token with the
//! tag and a serial already issued but absent from the registry is a freed handle; anything
//! else is not a handle at all. Each estimator sits behind its own lock, so calls on one
//! handle from several threads are serialized (never a data race), and calls on different
//! handles run in parallel: the registry's lock is held only to find the estimator.

use crate::BindingError;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// The magic tag in the low byte of every token.
pub(crate) const TAG: usize = 0xA5;

/// The bits of a token below its serial number.
const TAG_BITS: u32 = 8;

/// The live handles, by token, and the next serial number.
struct Registry<T> {
    next: usize,
    live: HashMap<usize, Arc<Mutex<T>>>,
}

/// A registry of handles to `T` (one per handle type, in a `static`).
pub(crate) struct Handles<T> {
    registry: Mutex<Option<Registry<T>>>,
}

/// Locks `mutex`, ignoring a poisoning: every body that changes a value behind these locks
/// runs inside `catch_unwind`, so a panic never unwinds through a held lock.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl<T> Handles<T> {
    /// An empty registry.
    pub(crate) const fn new() -> Self {
        Handles {
            registry: Mutex::new(None),
        }
    }

    /// Registers `value` and returns its token.
    ///
    /// # Errors
    /// [`BindingError::InvalidArgument`] once every serial number has been used.
    pub(crate) fn insert(&self, value: T) -> Result<usize, BindingError> {
        let mut registry = lock(&self.registry);
        let registry = registry.get_or_insert_with(|| Registry {
            next: 1,
            live: HashMap::new(),
        });
        let serial = registry.next;
        if serial > usize::MAX >> TAG_BITS {
            return Err(BindingError::invalid(
                "out",
                "every handle number has been used: no more handles can be created",
            ));
        }
        registry.next += 1;
        let token = (serial << TAG_BITS) | TAG;
        registry.live.insert(token, Arc::new(Mutex::new(value)));
        Ok(token)
    }

    /// Why `token` is not a live handle.
    fn refusal(token: usize, next: usize, what: &'static str) -> BindingError {
        let serial = token >> TAG_BITS;
        if token & ((1 << TAG_BITS) - 1) == TAG && serial >= 1 && serial < next {
            BindingError::InvalidHandle {
                what,
                message: "was freed: it is used after vislink_estimator_free (or freed twice)",
            }
        } else {
            BindingError::InvalidHandle {
                what,
                message: "is not a handle that vislink_estimator_new created",
            }
        }
    }

    /// The value of the live handle `token`, shared with the registry (no allocation).
    ///
    /// # Errors
    /// [`BindingError::InvalidHandle`] if `token` is not a live handle.
    pub(crate) fn get(
        &self,
        token: usize,
        what: &'static str,
    ) -> Result<Arc<Mutex<T>>, BindingError> {
        let registry = lock(&self.registry);
        let found = registry.as_ref().and_then(|r| r.live.get(&token).cloned());
        found.ok_or_else(|| Self::refusal(token, registry.as_ref().map_or(1, |r| r.next), what))
    }

    /// Removes the live handle `token` and returns its value (dropped by the caller, outside
    /// the registry's lock).
    ///
    /// # Errors
    /// [`BindingError::InvalidHandle`] if `token` is not a live handle.
    pub(crate) fn remove(
        &self,
        token: usize,
        what: &'static str,
    ) -> Result<Arc<Mutex<T>>, BindingError> {
        let mut registry = lock(&self.registry);
        let next = registry.as_ref().map_or(1, |r| r.next);
        registry
            .as_mut()
            .and_then(|r| r.live.remove(&token))
            .ok_or_else(|| Self::refusal(token, next, what))
    }
}

/// Runs `body` on the value behind `handle`, under its lock.
pub(crate) fn with<T, R>(value: &Mutex<T>, body: impl FnOnce(&mut T) -> R) -> R {
    body(&mut lock(value))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_tagged_never_reused_and_refused_once_freed() {
        let handles: Handles<u32> = Handles::new();
        let a = handles.insert(7).unwrap();
        let b = handles.insert(8).unwrap();
        assert_ne!(a, b);
        assert_eq!(a & 0xFF, TAG);
        assert_eq!(*lock(&handles.get(a, "h").unwrap()), 7);
        drop(handles.remove(a, "h").unwrap());
        let c = handles.insert(9).unwrap();
        assert_ne!(c, a, "a serial number is never reused");
        for error in [
            handles.get(a, "h").unwrap_err(),
            handles.remove(a, "h").unwrap_err(),
        ] {
            assert!(error.to_string().contains("was freed"), "{error}");
        }
        for token in [0, 8, 0x1234_5678, (1000 << 8) | TAG] {
            let error = handles.get(token, "h").unwrap_err();
            assert!(error.to_string().contains("is not a handle"), "{error}");
        }
        assert_eq!(*lock(&handles.get(b, "h").unwrap()), 8);
    }
}
