//! Compressed MCAP chunks: the TUM excerpt's bag written by the Python `rosbags` package
//! (`scripts/make_bag.py`, uncompressed chunks) rewritten by the `mcap` crate's writer with
//! zstd and with lz4 chunks reads back frame for frame as the original; a compressed chunk
//! whose CRC does not match its decompressed records, or whose data is damaged, is refused
//! with the file, the chunk's topics, offset and log times, and `vislink track --bag` on it
//! writes nothing. Skipped, saying so, where `python3` or `rosbags` is missing.

use std::path::{Path, PathBuf};
use std::process::Command;
use vislink_bag::source::{BagTrackFiles, track_bag};
use vislink_bag::{Bag, Frame, FrameStream};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Whether `python3` imports `rosbags`; prints why a test is skipped when not.
fn rosbags() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import rosbags, numpy, PIL"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!("skipped: python3 with the rosbags, numpy and pillow packages is not available");
    }
    ok
}

/// The excerpt as a rosbags bag (16UC1 depth, the /tf chain) in `dir`; its `.mcap` file.
fn rosbags_mcap(dir: &Path) -> PathBuf {
    let out = dir.join("tum");
    let o = Command::new("python3")
        .arg(repo().join("engines/bag/scripts/make_bag.py"))
        .arg(repo().join("data/tum-fr1-rpy"))
        .arg(&out)
        .output()
        .expect("run python3");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("an .mcap file")
}

/// Every message of the MCAP file `from` written again to `to` with chunks of about 1 MB
/// compressed by `compression` (and their CRCs computed).
fn recompress(from: &Path, to: &Path, compression: mcap::Compression) {
    let bytes = std::fs::read(from).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(to).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(compression))
        .chunk_size(Some(1 << 20))
        .create(file)
        .unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    w.finish().unwrap();
}

/// The frames of the bag at `path` (grey image with its depth), or the first error.
fn frames(path: &Path) -> Result<Vec<Frame>, String> {
    let bag = Bag::open(path).map_err(|e| e.to_string())?;
    let mut s = FrameStream::open(
        &bag,
        "/camera/rgb/image_raw",
        Some("/camera/depth_registered/image_raw"),
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    while let Some(f) = s.next_frame().map_err(|e| e.to_string())? {
        out.push(f);
    }
    Ok(out)
}

/// The chunk start offsets of the MCAP file at `path`, and their compressions.
fn chunks(path: &Path) -> Vec<(u64, String)> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset, c.compression.clone()))
        .collect()
}

/// A copy of `from` at `to` with the byte at `at` flipped.
fn flipped(from: &Path, to: &Path, at: u64) {
    let mut bytes = std::fs::read(from).unwrap();
    bytes[at as usize] ^= 0x10;
    std::fs::write(to, bytes).unwrap();
}

#[test]
fn zstd_and_lz4_chunks_read_as_the_uncompressed_bag() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let original = rosbags_mcap(dir.path());
    let expected = frames(&original).unwrap();
    assert_eq!(expected.len(), 40);
    assert!(expected.iter().all(|f| f.depth.is_some()));
    for (name, compression) in [
        ("zstd", mcap::Compression::Zstd),
        ("lz4", mcap::Compression::Lz4),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        recompress(&original, &path, compression);
        let c = chunks(&path);
        assert!(c.len() > 10, "{} chunks", c.len());
        assert!(c.iter().all(|(_, k)| k == name), "{c:?}");
        let size = std::fs::metadata(&path).unwrap().len();
        assert!(
            size < std::fs::metadata(&original).unwrap().len(),
            "{name} compresses"
        );
        assert!(frames(&path).unwrap() == expected, "{name}: other frames");
    }
}

#[test]
fn a_compressed_chunk_failing_its_crc_is_refused_and_nothing_is_written() {
    if !rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let original = rosbags_mcap(d);
    let zstd = d.join("zstd.mcap");
    recompress(&original, &zstd, mcap::Compression::Zstd);
    let (start, _) = chunks(&zstd)[5].clone();

    // The CRC field of the sixth chunk record (after opcode, length, two times and the
    // uncompressed size): the data decompresses, its CRC differs.
    let bad_crc = d.join("bad-crc.mcap");
    flipped(&zstd, &bad_crc, start + 33);
    let e = frames(&bad_crc).unwrap_err();
    println!("{e}");
    assert!(
        e.contains("bad-crc.mcap")
            && e.contains(&format!("zstd chunk at offset {start}"))
            && e.contains("CRC mismatch")
            && e.contains("decompressed zstd data")
            && e.contains("topic /camera/depth_registered/image_raw, /camera/rgb/image_raw")
            && e.contains("log times 130503")
            && e.contains("after log time 130503"),
        "{e}"
    );

    // A byte of its compressed data: the decompression or the CRC fails.
    let bad_data = d.join("bad-data.mcap");
    flipped(&zstd, &bad_data, start + 200);
    let e = frames(&bad_data).unwrap_err();
    println!("{e}");
    assert!(
        e.contains(&format!("zstd chunk at offset {start}"))
            && (e.contains("CRC mismatch") || e.contains("does not decompress")),
        "{e}"
    );

    // `vislink track --bag` on the damaged bag: the error, and no TRACKS.csv.
    let setup = d.join("setup.toml");
    std::fs::write(&setup, SETUP).unwrap();
    std::fs::copy(
        repo().join("data/tum-fr1-rpy/camera_info.yaml"),
        d.join("camera_info.yaml"),
    )
    .unwrap();
    let out = d.join("TRACKS.csv");
    let files = BagTrackFiles {
        setup: &setup,
        bag: &bad_crc,
        outputs: vislink_vision::run::TrackOutputs {
            out: &out,
            est: None,
            overlay: None,
        },
    };
    let e = track_bag(&vislink_registry::Registry::builtin(), files, &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("CRC mismatch") && e.contains("bad-crc.mcap"),
        "{e}"
    );
    assert!(!out.exists(), "nothing written");
    let left: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap()).collect();
    assert!(
        left.iter()
            .all(|e| !e.file_name().to_string_lossy().contains("TRACKS")),
        "no partial output"
    );
}

/// A setup for the excerpt's bag: its calibration and the motion from the /tf chain.
const SETUP: &str = r#"[robot]
kind = "camera"
[camera]
calibration = "camera_info.yaml"
[estimator]
scheme = "exact"
[bag]
image = "/camera/rgb/image_raw"
depth = "/camera/depth_registered/image_raw"
motion = "/tf"
fixed_frame = "world"
camera_frame = "camera_rgb_optical_frame"
"#;
