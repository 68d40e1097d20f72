//! Tests of the vislink command line, in one binary: the binary run as a user runs it.

mod attacks;
mod inputs;
mod messages;
mod outputs;
mod track;
mod track_bag;
