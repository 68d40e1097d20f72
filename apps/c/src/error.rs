//! The binding's errors: the Rust error behind every failed call, its C code
//! ([`VislinkStatus`]) and the calling thread's last error message.

use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use vislink_core::CoreError;
use vislink_replay::ReplayError;

/// What a call returns: `VISLINK_STATUS_OK` (0) on success, else the kind of failure; the
/// failure's text is then `vislink_last_error_message`.
///
/// Returned only (never read from C), so a C caller may compare it with any `int`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VislinkStatus {
    /// The call succeeded.
    Ok = 0,
    /// A pointer argument that must not be null was null (or was misaligned).
    NullPointer = 1,
    /// An argument was invalid: a buffer of the wrong length, a path that is not valid text,
    /// a count out of range, a handle poisoned by an earlier internal error.
    InvalidArgument = 2,
    /// The replay, or reading a setup, failed: an unreadable or invalid setup or log (the
    /// message names the file, line, column or key), an estimator failure on a log row, a
    /// failed write of the estimates.
    Replay = 3,
    /// The live estimator refused a call: an invalid state or input (a non-finite value, a
    /// point behind the camera), a failed prediction, or an estimate marked invalid.
    Estimator = 4,
    /// The live estimator was used before `vislink_estimator_initialize`.
    NotInitialized = 5,
    /// What the setup asks for is not available through this binding (a feature kind other
    /// than points, or a filter scheme, for the live estimator).
    Unsupported = 6,
    /// An internal error (a Rust panic) was caught at the boundary. A handle it happened in
    /// is poisoned: every later call on it but `vislink_estimator_free` fails.
    Internal = 7,
    /// The handle is not a live one: already freed (a use after free, a double free), or not
    /// created by `vislink_estimator_new`. Nothing was done.
    InvalidHandle = 8,
}

/// Why a call of the binding failed: the Rust error behind a [`VislinkStatus`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BindingError {
    /// A null (or misaligned) pointer argument.
    #[error("argument `{0}` is a null or misaligned pointer")]
    NullPointer(&'static str),
    /// An invalid argument, named.
    #[error("argument `{what}`: {message}")]
    InvalidArgument {
        /// The argument's name in the C declaration.
        what: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The replay or the setup failed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The live estimator refused a call; `message` names the components in the feature's
    /// terms (`X2`, `point 3`).
    #[error("{message}")]
    Estimator {
        /// The estimator's error.
        source: CoreError,
        /// Its text, with the feature's component names.
        message: String,
    },
    /// A handle that is not live (freed, or never created).
    #[error("argument `{what}`: the handle {message}")]
    InvalidHandle {
        /// The argument's name in the C declaration.
        what: &'static str,
        /// Why it is not live.
        message: &'static str,
    },
    /// Not available through the binding.
    #[error("{0}")]
    Unsupported(String),
    /// A panic caught at the boundary.
    #[error("internal error (a bug in vislink, please report it): {0}")]
    Internal(String),
}

impl BindingError {
    /// The C code of this error.
    pub fn status(&self) -> VislinkStatus {
        match self {
            BindingError::NullPointer(_) => VislinkStatus::NullPointer,
            BindingError::InvalidArgument { .. } => VislinkStatus::InvalidArgument,
            BindingError::Replay(_) => VislinkStatus::Replay,
            BindingError::Estimator {
                source: CoreError::NotInitialized,
                ..
            } => VislinkStatus::NotInitialized,
            BindingError::Estimator { .. } => VislinkStatus::Estimator,
            BindingError::InvalidHandle { .. } => VislinkStatus::InvalidHandle,
            BindingError::Unsupported(_) => VislinkStatus::Unsupported,
            BindingError::Internal(_) => VislinkStatus::Internal,
        }
    }

    /// An invalid argument `what`.
    pub(crate) fn invalid(what: &'static str, message: impl Into<String>) -> Self {
        BindingError::InvalidArgument {
            what,
            message: message.into(),
        }
    }
}

thread_local! {
    /// The message of the last failed call on this thread.
    static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

/// Records `error` as this thread's last error and returns its code.
pub(crate) fn fail(error: &BindingError) -> VislinkStatus {
    let text = error.to_string();
    LAST_ERROR.with(|last| {
        let mut last = last.borrow_mut();
        last.clear();
        last.push_str(&text);
    });
    error.status()
}

/// Calls `f` with this thread's last error message.
pub(crate) fn with_last_error<R>(f: impl FnOnce(&str) -> R) -> R {
    LAST_ERROR.with(|last| f(&last.borrow()))
}

/// The text of a panic's payload.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Runs one entry point's body: its error, or a panic caught here, becomes the returned code
/// and this thread's last error; nothing unwinds into C. For bodies that change no state
/// that outlives the call but what they create (which unwinding drops): a body that updates
/// a handle goes through [`guard_poisoning`].
pub(crate) fn guard(body: impl FnOnce() -> Result<(), BindingError>) -> VislinkStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => VislinkStatus::Ok,
        Ok(Err(e)) => fail(&e),
        Err(payload) => fail(&BindingError::Internal(panic_text(payload.as_ref()))),
    }
}

/// Like [`guard`] for a body that holds mutable state: `poisoned` is set when it panics, so
/// that a value left half-updated is not used again.
pub(crate) fn guard_poisoning(
    poisoned: &mut bool,
    body: impl FnOnce() -> Result<(), BindingError>,
) -> VislinkStatus {
    if *poisoned {
        return fail(&BindingError::invalid(
            "estimator",
            "the handle was poisoned by an earlier internal error; free it and create another",
        ));
    }
    // The only state the body can leave half-updated is what `poisoned` guards.
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => VislinkStatus::Ok,
        Ok(Err(e)) => fail(&e),
        Err(payload) => {
            *poisoned = true;
            fail(&BindingError::Internal(panic_text(payload.as_ref())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last() -> String {
        with_last_error(str::to_string)
    }

    #[test]
    fn a_panic_becomes_the_internal_code_and_poisons_what_it_was_updating() {
        let status = guard(|| panic!("the scheme broke"));
        assert_eq!(status, VislinkStatus::Internal);
        assert!(last().contains("the scheme broke"), "{}", last());
        let mut poisoned = false;
        let status = guard_poisoning(&mut poisoned, || panic!("half-way"));
        assert_eq!(status, VislinkStatus::Internal);
        assert!(poisoned);
        // A poisoned value is not used again, even by a body that would succeed.
        let status = guard_poisoning(&mut poisoned, || Ok(()));
        assert_eq!(status, VislinkStatus::InvalidArgument);
        assert!(last().contains("poisoned"), "{}", last());
    }

    #[test]
    fn an_error_is_recorded_and_a_success_leaves_the_last_one() {
        let status = guard(|| Err(BindingError::NullPointer("features")));
        assert_eq!(status, VislinkStatus::NullPointer);
        assert_eq!(
            last(),
            "argument `features` is a null or misaligned pointer"
        );
        assert_eq!(guard(|| Ok(())), VislinkStatus::Ok);
        assert!(last().contains("features"));
    }
}
