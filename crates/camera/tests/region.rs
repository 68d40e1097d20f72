//! The invertible region: where it ends, and what is refused beyond it.
