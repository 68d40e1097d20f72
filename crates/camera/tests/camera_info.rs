//! The camera_info reader.
