//! # vislink-c
//!
//! vislink's C ABI, for C and C++ control loops: the replay of a recorded log
//! ([`vislink_replay`](fn@vislink_replay), the same function as `vislink replay`, so EST.csv
//! is the same file byte for byte) and the live estimator behind an opaque handle
//! ([`VislinkEstimator`]: create it from a SETUP.toml, initialize, then predict and measure
//! every control period). The header `include/vislink.h` is generated from this crate by
//! cbindgen (`cbindgen.toml`); a test fails when the checked-in copy is stale.
//!
//! # Rules of the boundary
//! - **Errors.** Every call that can fail returns a [`VislinkStatus`] (`VISLINK_STATUS_OK`
//!   is 0); the failure's text is then [`vislink_last_error_message`], per thread.
//! - **No unwinding into C.** Every entry point runs inside `catch_unwind`; a panic (a bug)
//!   becomes `VISLINK_STATUS_INTERNAL` and poisons the handle it happened in.
//! - **Pointers.** A null or misaligned pointer is an error (`VISLINK_STATUS_NULL_POINTER`),
//!   never undefined behaviour; so is a buffer length other than the one the call needs
//!   (`VISLINK_STATUS_INVALID_ARGUMENT`). What the binding cannot check is the C caller's
//!   side: a pointer must point to as many values as its length says.
//! - **Ownership.** The caller owns every buffer and string it passes; the binding reads
//!   or writes them during the call only and keeps no pointer to them. The binding owns the
//!   handles it creates; the caller frees each with [`vislink_estimator_free`].
//!   Strings the binding returns ([`vislink_version`]) are static.
//! - **Handles.** A handle is a tagged token of the binding's registry of live handles,
//!   never an address the binding dereferences: a handle already freed (a use after free,
//!   a double free) or never created is refused with `VISLINK_STATUS_INVALID_HANDLE` and
//!   nothing happens. Tokens are never reused, so a freed handle never reaches a newer one.
//! - **Initialization.** Before [`vislink_estimator_initialize`], every getter of the
//!   estimate (features, depths, state, configuration, time, status) and every prediction
//!   or measurement returns `VISLINK_STATUS_NOT_INITIALIZED`; only the sizes
//!   ([`vislink_estimator_info`]) are known from the creation on.
//! - **Finite estimates.** A prediction whose end state the link cannot go on from (a
//!   state, configuration or interaction matrix that is not finite) is refused at that call
//!   (`VISLINK_STATUS_ESTIMATOR`): the state stays the one before, and the estimate is
//!   invalid until the next initialization.
//! - **Threads.** A handle may move between threads and be used from several: calls on one
//!   handle are serialized by its own lock, calls on different handles run in parallel.
//! - **Real time.** After [`vislink_estimator_new`], the calls of a control period
//!   (predict, measure, reading the state) allocate nothing, except to record an error's
//!   message when they fail.
//!
//! Features are in pixels relative to the principal point (`X = f x / z`, camera frame
//! x right, y down, z forward), depths in metres, times in seconds, the robot's inputs in
//! the SI units of its kind (architecture, "Replay format").

// A C ABI receives raw pointers: reading and writing through them needs `unsafe`, which the
// workspace denies everywhere else. Each unsafe block states the condition that makes it
// sound; the pointer checks live in `pointers`.
#![allow(unsafe_code)]

mod error;
mod estimator;
mod handles;
mod pointers;

pub use error::{BindingError, VislinkStatus};
pub use estimator::{
    VislinkEstimateStatus, VislinkEstimator, VislinkEstimatorInfo, VislinkHealth,
    vislink_estimator_configuration, vislink_estimator_depths, vislink_estimator_features,
    vislink_estimator_free, vislink_estimator_info, vislink_estimator_initialize,
    vislink_estimator_measure, vislink_estimator_measure_depths, vislink_estimator_new,
    vislink_estimator_predict, vislink_estimator_set_configuration, vislink_estimator_state,
    vislink_estimator_status, vislink_estimator_time,
};

use std::ffi::c_char;
use vislink_replay::ReplayOverrides;

/// The version of vislink this library was built from (`"0.1.0"`): a static NUL-terminated
/// string, never freed by the caller.
#[unsafe(no_mangle)]
pub extern "C" fn vislink_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// Copies the message of the last call that failed on this thread into `buffer` (`length`
/// bytes, the terminating NUL included), truncated to fit and always NUL-terminated when
/// `length > 0`; `buffer` may be null when `length` is 0. Returns the message's full length
/// in bytes without the NUL (as `snprintf` does): a result `>= length` means it was
/// truncated. The message is empty (0) if no call has failed on this thread yet; a call that
/// succeeds leaves it as it was.
///
/// # Safety
/// `buffer` is null or points to `length` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_last_error_message(buffer: *mut c_char, length: usize) -> usize {
    let copied = std::panic::catch_unwind(|| {
        error::with_last_error(|message| {
            let bytes = message.as_bytes();
            if length > 0 && !buffer.is_null() {
                let n = bytes.len().min(length - 1);
                // SAFETY: `buffer` is non-null and the caller guarantees `length` writable
                // bytes; `n + 1 <= length` are written, the message's bytes then a NUL.
                unsafe {
                    std::ptr::copy_nonoverlapping(bytes.as_ptr(), buffer.cast::<u8>(), n);
                    buffer.add(n).write(0);
                }
            }
            bytes.len()
        })
    });
    copied.unwrap_or(0)
}

/// Replays the log at `log_path` with the setup at `setup_path` and writes the estimates to
/// `out_path`: exactly what `vislink replay --setup SETUP --log LOG --out OUT [--scheme
/// NAME] [--substeps N]` writes (the same function), streamed row by row. `scheme_or_null`
/// replaces the setup's `[estimator] scheme` when not null (any scheme name, or the filter
/// `ekf`, `ekf:<scheme>`); `substeps_or_0` replaces its `substeps` when not 0.
///
/// The estimates are written to a temporary file beside `out_path`, renamed on success and
/// removed on failure. Paths are NUL-terminated strings, relative to the process's working
/// directory; the caller owns them.
///
/// Returns `VISLINK_STATUS_OK`, or `VISLINK_STATUS_REPLAY` with a message naming the file,
/// line, column or key at fault (the CLI's message), or `VISLINK_STATUS_NULL_POINTER` /
/// `VISLINK_STATUS_INVALID_ARGUMENT` for a bad argument.
///
/// # Safety
/// The three paths are null or NUL-terminated strings; `scheme_or_null` is null or a
/// NUL-terminated string. They stay valid during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vislink_replay(
    setup_path: *const c_char,
    log_path: *const c_char,
    out_path: *const c_char,
    scheme_or_null: *const c_char,
    substeps_or_0: usize,
) -> VislinkStatus {
    error::guard(|| {
        // SAFETY: forwarded from this function's contract.
        let (setup, log, out, scheme) = unsafe {
            (
                pointers::path(setup_path, "setup_path")?,
                pointers::path(log_path, "log_path")?,
                pointers::path(out_path, "out_path")?,
                pointers::optional_name(scheme_or_null, "scheme_or_null")?,
            )
        };
        let overrides = ReplayOverrides {
            scheme,
            substeps: (substeps_or_0 > 0).then_some(substeps_or_0),
            memory_limit: Some(vislink_registry::memory::DEFAULT_LIMIT),
            progress: None,
        };
        let registry = vislink_registry::Registry::builtin();
        vislink_replay::replay_files(&registry, &setup, &log, &out, &overrides)?;
        Ok(())
    })
}
