//! A frame's depth file is decoded only when the tracker needs a depth, at most once a
//! frame, and its errors name the file: on the committed recording, the dropped frames
//! and the blank ones leave their depth undecoded, the frames with births decode it.

use image::{ImageBuffer, Luma};
use std::path::PathBuf;
use vislink_vision::study::tum_setup;
use vislink_vision::{DepthImage, FrameDepth, FrameSource, Tracker, TrackerConfig, TumSource};

fn recording() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy")
}

#[test]
fn only_frames_that_need_a_depth_decode_it() {
    let dir = recording();
    let setup = tum_setup(&dir).unwrap();
    let mut tracker = Tracker::new(&setup, TrackerConfig::default()).unwrap();
    let mut source = TumSource::open(&dir).unwrap();
    let inputs = source.inputs().to_vec();
    let (mut next, mut k) = (0, 0);
    let (mut decoded, mut births_seen) = (0, 0);
    while let Some(frame) = source.next_frame().unwrap() {
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist).unwrap();
            next += 1;
        }
        assert!(frame.depth.is_some() && !frame.depth.is_decoded());
        let births = tracker.counters().births;
        if (10..16).contains(&k) {
            tracker.missing_frame(frame.t).unwrap();
            assert!(!frame.depth.is_decoded(), "dropped frame {k}");
        } else if k == 20 {
            // A blank image is a blackout frame: nothing is born or measured.
            let blank =
                image::GrayImage::from_pixel(frame.gray.width(), frame.gray.height(), [90].into());
            tracker.frame_lazy(frame.t, &blank, &frame.depth).unwrap();
            assert_eq!(tracker.counters().blank, 1);
            assert!(!frame.depth.is_decoded(), "blank frame {k}");
        } else {
            tracker
                .frame_lazy(frame.t, &frame.gray, &frame.depth)
                .unwrap();
            if tracker.counters().births > births {
                births_seen += 1;
                assert!(
                    frame.depth.is_decoded(),
                    "frame {k} gave births without a depth"
                );
            }
            decoded += usize::from(frame.depth.is_decoded());
        }
        k += 1;
    }
    assert!(
        births_seen > 0 && decoded >= births_seen,
        "{births_seen} {decoded}"
    );
}

/// With detections every third frame, the frames between them track without a depth: the
/// tracks followed frame to frame keep their reconstructed depth, so only the frames with
/// births decode theirs.
#[test]
fn frames_between_detections_decode_no_depth() {
    let dir = recording();
    let setup = tum_setup(&dir).unwrap();
    let config = TrackerConfig {
        detect_every: 3,
        ..TrackerConfig::default()
    };
    let mut tracker = Tracker::new(&setup, config).unwrap();
    let mut source = TumSource::open(&dir).unwrap();
    let inputs = source.inputs().to_vec();
    let (mut next, mut frames, mut decoded) = (0, 0, 0);
    while let Some(frame) = source.next_frame().unwrap() {
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist).unwrap();
            next += 1;
        }
        let births = tracker.counters().births;
        tracker
            .frame_lazy(frame.t, &frame.gray, &frame.depth)
            .unwrap();
        let born = tracker.counters().births > births;
        assert_eq!(frame.depth.is_decoded(), born, "frame {frames}");
        assert!(!born || frames % 3 == 0, "births at frame {frames}");
        frames += 1;
        decoded += usize::from(born);
    }
    assert!(
        decoded > 0 && 3 * decoded <= frames + 2,
        "{decoded} of {frames}"
    );
}

#[test]
fn a_depth_is_decoded_once_and_its_errors_name_the_file() {
    let work = tempfile::tempdir().unwrap();
    let path = work.path().join("d.png");
    let image: DepthImage = ImageBuffer::from_fn(4, 3, |x, y| Luma([(1000 * (x + 4 * y)) as u16]));
    image.save(&path).unwrap();
    let depth = FrameDepth::file(path.clone(), (4, 3));
    assert!(!depth.is_decoded());
    let first = depth.get().unwrap().unwrap();
    assert_eq!(first, &image);
    assert!(depth.is_decoded());
    let again = depth.get().unwrap().unwrap();
    assert!(std::ptr::eq(first, again), "decoded twice");
    // Another size than the grey image's, a file that is not there, one that is not a PNG.
    let e = FrameDepth::file(path.clone(), (5, 3))
        .get()
        .unwrap_err()
        .to_string();
    assert!(e.contains("d.png") && e.contains("does not match"), "{e}");
    let missing = work.path().join("none.png");
    let e = FrameDepth::file(missing, (4, 3))
        .get()
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.png"), "{e}");
    let bad = work.path().join("bad.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let e = FrameDepth::file(bad, (4, 3)).get().unwrap_err().to_string();
    assert!(e.contains("bad.png"), "{e}");
    // No depth, and one already in memory.
    assert!(FrameDepth::none().get().unwrap().is_none());
    assert!(FrameDepth::from(image.clone()).is_decoded());
}
