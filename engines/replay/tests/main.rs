//! Tests of vislink-replay, in one binary: logs and streams replayed against exact worlds and the
//! committed recording.
//! Tests that count the process's allocations run alone in their own binaries (`memory_budget`).

mod image_bounds;
mod real_tracks;
mod rolling_shutter;
mod stream_lines;
mod tables;
