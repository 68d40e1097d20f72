//! C arguments made safe to use: pointers checked for null and alignment, lengths checked
//! against what the call needs, strings read as paths and names.

use crate::BindingError;
use std::ffi::{CStr, c_char};
use std::path::PathBuf;

/// The longest buffer of `T` a slice may span (a Rust slice must fit in `isize::MAX` bytes).
fn max_len<T>() -> usize {
    isize::MAX.unsigned_abs() / std::mem::size_of::<T>().max(1)
}

/// Checks that a buffer pointer is usable: not null, aligned, and `len` within what a slice
/// may span.
fn check_buffer<T>(ptr: *const T, len: usize, what: &'static str) -> Result<(), BindingError> {
    if ptr.is_null() || !ptr.is_aligned() {
        return Err(BindingError::NullPointer(what));
    }
    if len > max_len::<T>() {
        return Err(BindingError::invalid(
            what,
            format!("length {len} is larger than any buffer"),
        ));
    }
    Ok(())
}

/// Checks that a buffer has the length the call needs.
pub(crate) fn expect_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), BindingError> {
    if expected == got {
        Ok(())
    } else {
        Err(BindingError::invalid(
            what,
            format!("expected a length of {expected}, got {got}"),
        ))
    }
}

/// The `len` values at `ptr`, read-only.
///
/// # Safety
/// `ptr` is null, or points to `len` initialized `T`s that nothing writes while the returned
/// slice lives (for the duration of the C call that passed them).
pub(crate) unsafe fn input<'a, T>(
    ptr: *const T,
    len: usize,
    what: &'static str,
) -> Result<&'a [T], BindingError> {
    check_buffer(ptr, len, what)?;
    // SAFETY: `ptr` is non-null and aligned, `len` fits a slice (checked above), and the
    // caller guarantees `len` initialized values not written meanwhile.
    Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// Writes `values` to the buffer of `len` doubles at `ptr`, after checking that `len` is
/// the number of values (nothing is written otherwise).
///
/// # Safety
/// `ptr` is null, or points to `len` writable doubles (initialized or not) that nothing else
/// reads or writes during the call.
pub(crate) unsafe fn write_values(
    ptr: *mut f64,
    len: usize,
    what: &'static str,
    values: impl ExactSizeIterator<Item = f64>,
) -> Result<(), BindingError> {
    check_buffer(ptr.cast_const(), len, what)?;
    expect_len(what, values.len(), len)?;
    for (i, v) in values.enumerate().take(len) {
        // SAFETY: `ptr` is non-null and aligned (checked), `i < len` and the caller
        // guarantees `len` writable doubles. The value is written through the raw pointer,
        // never through a reference, so the memory may be uninitialized.
        unsafe { ptr.add(i).write(v) };
    }
    Ok(())
}

/// The NUL-terminated string at `ptr`.
///
/// # Safety
/// `ptr` is null, or points to a NUL-terminated string that stays valid and unchanged for
/// the duration of the C call.
unsafe fn c_str<'a>(ptr: *const c_char, what: &'static str) -> Result<&'a CStr, BindingError> {
    if ptr.is_null() {
        return Err(BindingError::NullPointer(what));
    }
    // SAFETY: non-null; the caller guarantees a NUL-terminated string, valid meanwhile.
    Ok(unsafe { CStr::from_ptr(ptr) })
}

/// The file path at `ptr` (a NUL-terminated string: on Unix any bytes, elsewhere UTF-8).
///
/// # Safety
/// As [`c_str`].
pub(crate) unsafe fn path(ptr: *const c_char, what: &'static str) -> Result<PathBuf, BindingError> {
    // SAFETY: forwarded from this function's contract.
    let text = unsafe { c_str(ptr, what) }?;
    if text.is_empty() {
        return Err(BindingError::invalid(what, "the path is empty"));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(text.to_bytes())))
    }
    #[cfg(not(unix))]
    {
        text.to_str()
            .map(PathBuf::from)
            .map_err(|_| BindingError::invalid(what, "the path is not valid UTF-8"))
    }
}

/// The optional name at `ptr`: `None` for a null pointer, else its UTF-8 text.
///
/// # Safety
/// As [`c_str`].
pub(crate) unsafe fn optional_name(
    ptr: *const c_char,
    what: &'static str,
) -> Result<Option<String>, BindingError> {
    if ptr.is_null() {
        return Ok(None);
    }
    // SAFETY: forwarded from this function's contract.
    let text = unsafe { c_str(ptr, what) }?;
    text.to_str()
        .map(|s| Some(s.to_string()))
        .map_err(|_| BindingError::invalid(what, "the name is not valid UTF-8"))
}
