//! Re-acquisition on the committed real recording (TUM RGB-D fr1/rpy, 40 frames): a 0.5 s
//! blackout dropped; at the first frame back the tracks seen before it get their labels
//! back by appearance (at least 40 of the 150), and at least 80 % of them where the last
//! sight's plain 21 x 21 window matches the new image (NCC > 0.7: the window is not warped
//! here, so a roll or blur in the blackout lowers the score of right matches too).

use std::collections::HashMap;
use std::path::PathBuf;
use vislink_vision::study::tum_setup;
use vislink_vision::{FrameSource, RowSource, Tracker, TrackerConfig, TumSource};

fn recording() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy")
}

/// The zero-mean normalized cross-correlation of the 21 x 21 windows of `a` at `p` and of
/// `b` at `q` (nearest pixels).
fn ncc(a: &image::GrayImage, p: (f64, f64), b: &image::GrayImage, q: (f64, f64)) -> f64 {
    let window = |img: &image::GrayImage, (u, v): (f64, f64)| -> Vec<f64> {
        let (cu, cv) = (u.round() as i64, v.round() as i64);
        let mut w = Vec::new();
        for y in cv - 10..=cv + 10 {
            for x in cu - 10..=cu + 10 {
                let (x, y) = (x.clamp(0, 639) as u32, y.clamp(0, 479) as u32);
                w.push(f64::from(img.get_pixel(x, y).0[0]));
            }
        }
        let m = w.iter().sum::<f64>() / w.len() as f64;
        w.iter().map(|x| x - m).collect()
    };
    let (x, y) = (window(a, p), window(b, q));
    let xy: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
    let xx: f64 = x.iter().map(|a| a * a).sum();
    let yy: f64 = y.iter().map(|b| b * b).sum();
    xy / (xx * yy).sqrt()
}

#[test]
fn tracks_are_reacquired_after_a_half_second_blackout() {
    let dir = recording();
    let setup = tum_setup(&dir).unwrap();
    let mut tracker = Tracker::new(&setup, TrackerConfig::default()).unwrap();
    let mut source = TumSource::open(&dir).unwrap();
    let inputs = source.inputs().to_vec();
    let mut next = 0;
    let mut t0 = None;
    // Each track's last tracked position and image before the blackout.
    let mut before: HashMap<String, (f64, f64)> = HashMap::new();
    let mut before_image = None;
    let mut after = None;
    while let Some(frame) = source.next_frame().unwrap() {
        let first = *t0.get_or_insert(frame.t);
        while next < inputs.len() && inputs[next].t <= frame.t {
            tracker.input(inputs[next].t, inputs[next].twist).unwrap();
            next += 1;
        }
        let rel = frame.t - first;
        if (0.3..0.8).contains(&rel) {
            tracker.missing_frame(frame.t).unwrap();
            continue;
        }
        let rows = tracker
            .frame_lazy(frame.t, &frame.gray, &frame.depth)
            .unwrap();
        if rel < 0.3 {
            before = rows
                .iter()
                .filter(|r| r.source != RowSource::Predicted)
                .map(|r| (r.id.to_string(), (r.u, r.v)))
                .collect();
            before_image = Some(frame.gray.clone());
        } else if after.is_none() {
            let back: Vec<_> = rows
                .iter()
                .filter(|r| r.source == RowSource::Reacquired)
                .map(|r| (r.id.to_string(), (r.u, r.v)))
                .collect();
            after = Some((back, frame.gray.clone()));
        }
    }
    let (back, image) = after.expect("frames after the blackout");
    let old = before_image.expect("frames before the blackout");
    let matched = back
        .iter()
        .filter(|(id, uv)| {
            before
                .get(id)
                .is_some_and(|&p| ncc(&old, p, &image, *uv) > 0.7)
        })
        .count();
    println!(
        "0.5 s blackout on the excerpt: {} of {} tracks seen before re-acquired, {matched} \
         matching their last sight (NCC > 0.7)",
        back.len(),
        before.len()
    );
    assert!(back.len() >= 40, "only {} re-acquired", back.len());
    assert!(
        matched * 10 >= back.len() * 8,
        "{matched} of {} re-acquired match their last sight",
        back.len()
    );
}
