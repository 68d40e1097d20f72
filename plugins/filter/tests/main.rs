//! Tests of vislink-filter, in one binary: its algebra against dense references and its tracks
//! against exact worlds.

mod algebra;
mod tracks;
