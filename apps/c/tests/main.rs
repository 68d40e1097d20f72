//! The C binding's tests, in one binary: the ABI called as C calls it, the C and C++ examples
//! built and run against the header and the libraries, and the header up to date.

mod abi;
mod examples;
mod header;
