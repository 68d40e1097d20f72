//! Tests of vislink-camera.
