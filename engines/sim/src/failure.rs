//! Failure schedules: at which control instants the camera delivers an image.
//!
//! The paper's §3.2 runs a task during which the camera fails; its footnote 6 and §3 also
//! describe a camera slower than the control loop (`Tc > Ts`), where reconstructed features
//! refresh the control between two frames. Both are schedules of image availability over
//! the control steps `k` (`t_k = k Ts`).

use std::ops::Range;

/// When the camera delivers an image, by control step `k` (instant `t_k = k Ts`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FailureSchedule {
    /// An image at every step: no failure.
    Never,
    /// The camera fails at step `step` and never recovers (the paper's simulation: from
    /// step 50 to the end).
    From {
        /// First step without an image.
        step: usize,
    },
    /// The image is lost over each window `[start, end)` of steps and available elsewhere.
    Windows(Vec<Range<usize>>),
    /// A slow camera: one frame every `every` control periods (`Tc = every · Ts`), at the
    /// steps `k` with `k mod every = 0`; between frames there is no image.
    SlowCamera {
        /// Control periods per camera frame (at least 1).
        every: usize,
    },
}

impl FailureSchedule {
    /// Whether an image is available at step `k`.
    ///
    /// ```
    /// use vislink_sim::failure::FailureSchedule;
    /// let slow = FailureSchedule::SlowCamera { every: 3 };
    /// assert_eq!((0..7).map(|k| slow.image_at(k)).collect::<Vec<_>>(),
    ///            [true, false, false, true, false, false, true]);
    /// assert!(!FailureSchedule::From { step: 50 }.image_at(50));
    /// ```
    pub fn image_at(&self, k: usize) -> bool {
        match self {
            FailureSchedule::Never => true,
            FailureSchedule::From { step } => k < *step,
            FailureSchedule::Windows(windows) => !windows.iter().any(|w| w.contains(&k)),
            FailureSchedule::SlowCamera { every } => *every <= 1 || k.is_multiple_of(*every),
        }
    }

    /// The first step without an image at or after step 0, if any within `steps`.
    pub fn first_loss(&self, steps: usize) -> Option<usize> {
        (0..=steps).find(|&k| !self.image_at(k))
    }

    /// A short description for tables and plots (e.g. `camera lost from step 50`).
    pub fn describe(&self) -> String {
        match self {
            FailureSchedule::Never => "no failure".into(),
            FailureSchedule::From { step } => format!("camera lost from step {step} to the end"),
            FailureSchedule::Windows(w) => {
                let parts: Vec<String> = w
                    .iter()
                    .map(|r| format!("[{}, {})", r.start, r.end))
                    .collect();
                format!("camera lost over steps {}", parts.join(", "))
            }
            FailureSchedule::SlowCamera { every } => {
                format!("slow camera: one frame every {every} control periods")
            }
        }
    }
}
