//! The book's "Front end" figures on a TUM RGB-D folder:
//! `cargo run --release -p vislink-vision --example front_end -- DIR`
//! (DIR defaults to the committed excerpt): tracks lost in view, prediction-aided against
//! plain KLT, with every frame, 1 in 2 and 1 in 4 kept.

use std::path::PathBuf;
use vislink_vision::Guess;
use vislink_vision::study::lost_tracks;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tum-fr1-rpy"),
        PathBuf::from,
    );
    println!(
        "| frames kept | lost in view, from last positions | lost in view, from predictions | change | mean life (frames), last / predicted |"
    );
    println!("|---|---:|---:|---:|---:|");
    for keep in [1, 2, 4] {
        let last = lost_tracks(&dir, keep, Guess::Last)?;
        let pred = lost_tracks(&dir, keep, Guess::Prediction)?;
        let change = 100.0 * (pred.lost_in_view as f64 - last.lost_in_view as f64)
            / last.lost_in_view.max(1) as f64;
        println!(
            "| 1 in {keep} | {} | {} | {change:+.1} % | {:.1} / {:.1} |",
            last.lost_in_view,
            pred.lost_in_view,
            last.mean_life(),
            pred.mean_life()
        );
    }
    Ok(())
}
