//! Tests of vislink-vision, in one binary: the tracker on the committed recording, against OpenCV
//! and on scenes rendered exactly.
//! Tests that count the process's allocations run alone in their own binaries (`allocations`).

mod clock;
mod lazy_depth;
mod opencv;
mod reacquisition;
mod synthetic;
