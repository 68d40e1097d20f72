//! OpenCV as an outside reference.
