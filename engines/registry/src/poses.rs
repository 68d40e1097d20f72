//! A free camera's inputs from a trajectory of poses: `vislink inputs --poses`.
//!
//! The poses are a TUM RGB-D trajectory (`t tx ty tz qx qy qz qw` per line, whitespace
//! separated, `#` comments): the pose `T_wc` of the camera's optical frame in a world
//! frame, its quaternion normalized as it is read. Between two consecutive poses the camera
//! robot (`[robot] kind = "camera"`) holds the body twist that takes the first to the second
//! in their time step exactly, `ξ_k = log(T_k⁻¹ T_{k+1}) / (t_{k+1} − t_k)` (the SE(3)
//! logarithm, math §3.5, [`vislink_core::twist_between`]), so that integrating the twists
//! from the first pose by the camera's exact motion `T(t_k + τ) = T_k exp(τ ξ_k^)` gives
//! every pose back. The camera robot logs no configuration column (its pose starts at the
//! identity, and its interaction with the features does not depend on it), so INPUTS.csv is
//! `t,vx,vy,vz,wx,wy,wz`; the last pose's row repeats the last twist (a replay ends at its
//! last input row, so that twist is never integrated).

use crate::RegistryError;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::io::{BufRead, Write};
use vislink_core::text::{ShortNumber, quote};
use vislink_core::twist_between;

/// The longest line of a poses file, bytes: a TUM line is under 200.
pub const MAX_LINE: usize = 4096;

/// The header of the inputs written.
pub const HEADER: &str = "t,vx,vy,vz,wx,wy,wz";

/// What [`write_inputs`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosesSummary {
    /// Poses read (= rows written).
    pub poses: u64,
    /// The first pose's time, s.
    pub t_first: f64,
    /// The last pose's time, s.
    pub t_last: f64,
}

/// An error at `line` (and `column`) of the poses file `file`.
fn error(file: &str, line: usize, column: Option<usize>, message: String) -> RegistryError {
    RegistryError::Located {
        file: file.to_string(),
        line: Some(line),
        column,
        key: None,
        message,
    }
}

/// One pose of the file: its time and `T_wc`.
struct Pose {
    t: f64,
    pose: Isometry3<f64>,
    line: usize,
}

/// The pose of one line's eight fields, or why not.
fn parse(file: &str, line: usize, text: &str) -> Result<Pose, RegistryError> {
    let mut values = [0.0; 8];
    let mut count = 0;
    let mut position = 0;
    for field in text.split_whitespace() {
        // The field's 1-based column in characters.
        let offset = text[position..].find(field).map_or(0, |o| o + position);
        position = offset + field.len();
        let column = text[..offset].chars().count() + 1;
        if count == 8 {
            return Err(error(
                file,
                line,
                Some(column),
                "more than 8 values: a pose line is `t tx ty tz qx qy qz qw`".into(),
            ));
        }
        let value: f64 = field.parse().map_err(|_| {
            error(
                file,
                line,
                Some(column),
                format!("`{}` is not a number", quote(field)),
            )
        })?;
        if !value.is_finite() {
            return Err(error(
                file,
                line,
                Some(column),
                format!("{} is not finite", quote(field)),
            ));
        }
        values[count] = value;
        count += 1;
    }
    if count < 8 {
        return Err(error(
            file,
            line,
            None,
            format!("{count} values, not 8: a pose line is `t tx ty tz qx qy qz qw`"),
        ));
    }
    let [t, tx, ty, tz, qx, qy, qz, qw] = values;
    // Scaled by its largest component first, so that no square overflows or underflows:
    // any non-zero quaternion is a rotation once normalized.
    let largest = [qx, qy, qz, qw].iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if largest == 0.0 {
        return Err(error(
            file,
            line,
            Some(column_of(text, 4)),
            "the quaternion (qx, qy, qz, qw) is zero: it is no rotation".into(),
        ));
    }
    let q = Quaternion::new(qw, qx, qy, qz) / largest;
    let rotation = UnitQuaternion::from_quaternion(q);
    Ok(Pose {
        t,
        pose: Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation),
        line,
    })
}

/// The 1-based column of the `index`-th (0-based) whitespace-separated field of `text`.
fn column_of(text: &str, index: usize) -> usize {
    let mut fields = 0;
    let mut previous_space = true;
    for (chars, c) in text.chars().enumerate() {
        let space = c.is_whitespace();
        if previous_space && !space {
            if fields == index {
                return chars + 1;
            }
            fields += 1;
        }
        previous_space = space;
    }
    1
}

/// Writes one row of inputs.
fn row(out: &mut dyn Write, t: f64, twist: &vislink_core::Twist) -> std::io::Result<()> {
    let (v, w) = (twist.linear, twist.angular);
    writeln!(out, "{t},{},{},{},{},{},{}", v.x, v.y, v.z, w.x, w.y, w.z)
}

/// Reads the poses of `poses` (named `file` in messages) and writes the free camera's
/// INPUTS.csv to `out`, streaming: one row per pose, the twist held from it to the next.
///
/// # Errors
/// [`RegistryError::Located`] at the poses file's line (and column) for a line that is not 8
/// finite numbers, a quaternion of norm (near) zero, a time that does not increase, a line
/// longer than [`MAX_LINE`], bytes that are not UTF-8, fewer than two poses;
/// [`RegistryError::Write`] if `out` fails.
pub fn write_inputs(
    poses: &mut dyn BufRead,
    file: &str,
    (out, out_name): (&mut dyn Write, &str),
) -> Result<PosesSummary, RegistryError> {
    let write = |e: std::io::Error| RegistryError::Write {
        path: out_name.to_string(),
        message: e.to_string(),
    };
    writeln!(out, "{HEADER}").map_err(write)?;
    let mut previous: Option<Pose> = None;
    let mut last_twist = None;
    let mut summary = PosesSummary {
        poses: 0,
        t_first: 0.0,
        t_last: 0.0,
    };
    let mut buffer = Vec::with_capacity(256);
    let mut line = 0;
    while let Some(text) = next_pose_line(poses, &mut buffer, file, &mut line)? {
        let pose = parse(file, line, text)?;
        match &previous {
            None => summary.t_first = pose.t,
            Some(p) => {
                let twist = twist_to(p, &pose, file, (line, text))?;
                row(out, p.t, &twist).map_err(write)?;
                last_twist = Some(twist);
            }
        }
        summary.poses += 1;
        summary.t_last = pose.t;
        previous = Some(pose);
    }
    match (previous, last_twist) {
        (Some(p), Some(twist)) => row(out, p.t, &twist).map_err(write)?,
        _ => {
            return Err(error(
                file,
                line.max(1),
                None,
                format!(
                    "{} pose(s): the inputs need at least two (a twist between consecutive poses)",
                    summary.poses
                ),
            ));
        }
    }
    Ok(summary)
}

/// The next line of the poses file that holds a pose (blank lines and `#` comments skipped),
/// without its line ending; `line` counts the lines read. `None` at the end of the file.
fn next_pose_line<'b>(
    poses: &mut dyn BufRead,
    buffer: &'b mut Vec<u8>,
    file: &str,
    line: &mut usize,
) -> Result<Option<&'b str>, RegistryError> {
    loop {
        buffer.clear();
        let read = std::io::Read::take(&mut *poses, MAX_LINE as u64 + 1)
            .read_until(b'\n', buffer)
            .map_err(|e| error(file, *line + 1, None, format!("could not read it: {e}")))?;
        if read == 0 {
            return Ok(None);
        }
        *line += 1;
        if buffer.len() > MAX_LINE {
            return Err(error(
                file,
                *line,
                None,
                format!("the line is longer than {MAX_LINE} bytes"),
            ));
        }
        let text = std::str::from_utf8(buffer).map_err(|e| {
            error(
                file,
                *line,
                None,
                format!("not UTF-8 text (byte {})", e.valid_up_to() + 1),
            )
        })?;
        let text = text.trim_end_matches(['\n', '\r']);
        if !(text.trim().is_empty() || text.trim_start().starts_with('#')) {
            // Re-borrowed for the caller: the buffer is not touched until the next call.
            let text = std::str::from_utf8(&buffer[..text.len()]).unwrap_or_default();
            return Ok(Some(text));
        }
    }
}

/// The camera's body twist from pose `p` to `pose` (read at `line`, whose text is `text`):
/// refused if the time does not increase or the twist is not finite.
fn twist_to(
    p: &Pose,
    pose: &Pose,
    file: &str,
    (line, text): (usize, &str),
) -> Result<vislink_core::Twist, RegistryError> {
    if pose.t <= p.t {
        return Err(error(
            file,
            line,
            Some(column_of(text, 0)),
            format!(
                "t = {} s does not increase (line {}: t = {} s)",
                ShortNumber(pose.t),
                p.line,
                ShortNumber(p.t)
            ),
        ));
    }
    let twist = twist_between(&p.pose, &pose.pose, pose.t - p.t);
    if !(twist.linear.iter().chain(twist.angular.iter())).all(|x| x.is_finite()) {
        return Err(error(
            file,
            line,
            None,
            format!(
                "the twist from line {} is not finite (a time step of {} s)",
                p.line,
                ShortNumber(pose.t - p.t)
            ),
        ));
    }
    Ok(twist)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(text: &str) -> Result<String, String> {
        let mut out = Vec::new();
        write_inputs(&mut text.as_bytes(), "poses.txt", (&mut out, "inputs.csv"))
            .map(|_| String::from_utf8(out).unwrap())
            .map_err(|e| e.to_string())
    }

    #[test]
    fn a_pure_translation_gives_its_velocity() {
        let text = "# t tx ty tz qx qy qz qw\n1 0 0 0 0 0 0 1\n\n1.5 0.1 0 0.2 0 0 0 1\n";
        let out = run(text).unwrap();
        assert_eq!(
            out,
            "t,vx,vy,vz,wx,wy,wz\n1,0.2,0,0.4,0,0,0\n1.5,0.2,0,0.4,0,0,0\n"
        );
    }

    #[test]
    fn bad_lines_are_placed() {
        let good = "0 0 0 0 0 0 0 1\n";
        for (text, place, what) in [
            ("0 0 0 0 0 0 0 1 9\n", "poses.txt:1:17", "more than 8"),
            ("0 0 0 0 0 0 1\n", "poses.txt:1", "7 values"),
            ("0 0 x 0 0 0 0 1\n", "poses.txt:1:5", "`x` is not a number"),
            ("0 0 0 inf 0 0 0 1\n", "poses.txt:1:7", "not finite"),
            ("0 0 0 0 NaN 0 0 1\n", "poses.txt:1:9", "not finite"),
            ("0 0 0 0 0 0 0 0\n", "poses.txt:1:9", "is zero"),
            ("0 0 0 0 -0 0 0 0\n", "poses.txt:1:9", "is zero"),
        ] {
            let e = run(text).unwrap_err();
            assert!(e.starts_with(place) && e.contains(what), "{text}: {e}");
            assert!(!e.contains("0000000000"), "{e}");
        }
        let e = run(&format!("{good}# c\n-1 0 0 0 0 0 0 1\n")).unwrap_err();
        assert!(
            e.starts_with("poses.txt:3:1") && e.contains("does not increase (line 1"),
            "{e}"
        );
        let e = run(&format!("{good}0 1 0 0 0 0 0 1\n")).unwrap_err();
        assert!(e.contains("does not increase"), "{e}");
        let e = run(good).unwrap_err();
        assert!(e.contains("1 pose(s)"), "{e}");
        let e = run(&"9".repeat(MAX_LINE + 10)).unwrap_err();
        assert!(e.contains("longer than 4096 bytes"), "{e}");
        let e = run("0 0 0 0 0 0 0 \u{ff}\n").unwrap_err();
        assert!(e.contains("not a number"), "{e}");
        // A quaternion of any non-zero length is normalized: 1e300 and 1e-300 times a unit
        // one give the same twist as the unit one.
        let numbers = |text: &str| -> Vec<f64> {
            text.lines()
                .skip(1)
                .flat_map(|l| {
                    l.split(',')
                        .map(|c| c.parse::<f64>().unwrap())
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        let unit = numbers(&run("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0.6 0.8\n").unwrap());
        for scale in [1e300, 1e-300] {
            let text = format!(
                "0 0 0 0 0 0 0 {scale}\n1 1 0 0 0 0 {} {}\n",
                0.6 * scale,
                0.8 * scale
            );
            let scaled = numbers(&run(&text).unwrap());
            assert!(unit.iter().zip(&scaled).all(|(a, b)| (a - b).abs() < 1e-14));
            assert_eq!(unit.len(), scaled.len());
        }
    }
}
