//! Tests of vislink-stream, in one binary, each against the exact geometry of a camera moving past
//! fixed points.
//! Tests that count the process's allocations run alone in their own binaries
//! (`exposure_allocation`, `memory`, `spike`).

mod filter;
mod lifecycle;
mod limits;
mod reacquisition;
mod rolling_shutter;
mod transactional;
