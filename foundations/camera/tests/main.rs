//! Tests of vislink-camera, in one binary: geometry is the judge. Points are made in the
//! camera frame, projected through the lens, and must come back exactly; an outside
//! reference (OpenCV, when Python has it) checks the models themselves.

mod support;

mod camera_info;
mod folds;
mod lenses;
mod opencv;
mod region;
