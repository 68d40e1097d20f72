//! Tests of vislink-bag, in one binary: bags written and read back, compressed, malformed, and
//! against the rosbags package.

mod compressed;
mod errors;
mod motion_kinds;
mod replay;
mod rosbags;
