//! The ranges every file of the tools accepts, in one place: a scenario and a replay setup
//! describe the same robot and camera, and refuse the same values with the same words.
//!
//! Each rule returns the value, or the message `VALUE is out of range: REQUIREMENT` (the
//! caller places it at its key, line and column).

use std::ops::RangeInclusive;
use vislink_core::text::ShortNumber;

/// The largest scenario or setup file a tool reads, bytes (1 MiB: the bundled scenarios are
/// a few kB; a larger file is refused before it is buffered).
pub const MAX_TOML_BYTES: u64 = 1 << 20;

/// The most sub-steps per control period (or per log row): a run's work grows with it.
pub const MAX_SUBSTEPS: usize = 10_000;

/// The accepted sub-step counts.
pub const SUBSTEPS: RangeInclusive<usize> = 1..=MAX_SUBSTEPS;

fn out_of_range(value: f64, requirement: &str) -> String {
    format!("{} is out of range: {requirement}", ShortNumber(value))
}

fn within(value: f64, ok: bool, requirement: &str) -> Result<f64, String> {
    if !value.is_finite() {
        Err(format!(
            "{} is not finite: {requirement}",
            ShortNumber(value)
        ))
    } else if ok {
        Ok(value)
    } else {
        Err(out_of_range(value, requirement))
    }
}

/// A focal length `f` (or `fx`, `fy`), pixels: in `[1, 1e6]` (a pinhole camera's focal
/// length is hundreds to thousands of pixels; below one pixel the projection would put a
/// whole view in a pixel).
pub fn focal_length(f: f64) -> Result<f64, String> {
    within(
        f,
        (1.0..=1e6).contains(&f),
        "the focal length must be positive, in [1, 1e6] pixels",
    )
}

/// An image dimension (width or height), pixels: in `[1, 1e6]`.
pub fn image_dimension(size: f64) -> Result<f64, String> {
    within(
        size,
        (1.0..=1e6).contains(&size),
        "the image size must be in [1, 1e6] pixels",
    )
}

/// A principal-point coordinate, raw pixels: `|u0|, |v0| <= 1e6`.
pub fn principal_point(c: f64) -> Result<f64, String> {
    within(
        c,
        c.abs() <= 1e6,
        "a principal point coordinate must be finite, at most 1e6 pixels",
    )
}

/// The Super-Scout's `dx`, m: `0.001 <= |dx| <= 10` (the camera's lateral velocity comes
/// from the pan centre's offset `dx`; at `dx = 0` the base's rotation and the pan's cannot be
/// told apart and the camera is not controllable, `det J_r = -dx`).
pub fn superscout_dx(dx: f64) -> Result<f64, String> {
    within(
        dx,
        (1e-3..=10.0).contains(&dx.abs()),
        "|dx| must be in [0.001, 10] m (det J_r = -dx: the camera is not controllable at dx = 0)",
    )
}

/// A robot offset (the Super-Scout's `cx`, `cy`, `height`), m: `|value| <= 10`.
pub fn offset(value: f64) -> Result<f64, String> {
    within(value, value.abs() <= 10.0, "|value| must be at most 10 m")
}

/// A sub-step count: in [`SUBSTEPS`].
pub fn substeps(n: i64) -> Result<usize, String> {
    match usize::try_from(n) {
        Ok(n) if SUBSTEPS.contains(&n) => Ok(n),
        _ => Err(format!(
            "{n} is out of range: the number of sub-steps must be in 1..={MAX_SUBSTEPS}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_print_numbers_briefly() {
        let e = focal_length(1e-300).unwrap_err();
        assert_eq!(
            e,
            "1e-300 is out of range: the focal length must be positive, in [1, 1e6] pixels"
        );
        assert!(superscout_dx(0.0).is_err());
        assert!(superscout_dx(-0.1).is_ok());
        assert!(offset(f64::NAN).is_err());
        assert_eq!(substeps(10), Ok(10));
        assert!(substeps(0).is_err() && substeps(10_001).is_err() && substeps(-1).is_err());
    }
}
