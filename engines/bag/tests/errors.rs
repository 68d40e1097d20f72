//! vislink's own bags ([`BagWriter`]) read back, and damaged: the chunk CRC that the writer
//! computes catches a flipped byte, with the topic of the chunk and the last log time read;
//! an output bag that exists already is refused and an unfinished one leaves nothing.

use vislink_bag::msgs::{self, Header, Time, TwistStamped};
use vislink_bag::{Bag, BagWriter};

/// A bag of `n` TwistStamped at 10 Hz on /twist with `linear.x = k`.
fn twist_bag(path: &std::path::Path, n: usize) {
    let mut w = BagWriter::create(path).unwrap();
    let c = w
        .add_topic(
            "/twist",
            "geometry_msgs/msg/TwistStamped",
            b"std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        )
        .unwrap();
    for k in 0..n {
        let mut m = TwistStamped {
            header: Header {
                stamp: Time::from_nanoseconds(1_000_000_000 + k as i64 * 100_000_000).unwrap(),
                frame_id: "cam".into(),
            },
            twist: Default::default(),
        };
        m.twist.linear.x = k as f64;
        w.write(c, m.header.stamp, &msgs::encode(&m).unwrap())
            .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_written_bag_reads_back_and_a_flipped_byte_fails_its_crc() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out");
    twist_bag(&path, 50_000);
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.topics()[0].count, 50_000);
    let mut m = bag.messages(&["/twist"]).unwrap();
    let mut k = 0;
    while let Some(raw) = m.next_message().unwrap() {
        let t: TwistStamped = msgs::decode(raw.data).unwrap();
        assert_eq!(t.twist.linear.x, k as f64);
        assert_eq!(raw.log_time, 1_000_000_000 + k * 100_000_000);
        k += 1;
    }
    assert_eq!(k, 50_000);
    let meta = std::fs::read_to_string(path.join("metadata.yaml")).unwrap();
    assert!(meta.contains("storage_identifier: mcap") && meta.contains("message_count: 50000"));

    let mcap = path.join("out_0.mcap");
    let mut bytes = std::fs::read(&mcap).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(&mcap, &bytes).unwrap();
    let bag = Bag::open(&path).unwrap();
    let mut m = bag.messages(&[]).unwrap();
    let e = loop {
        match m.next_message() {
            Ok(Some(_)) => {}
            Ok(None) => panic!("the flipped byte went unnoticed"),
            Err(e) => break e.to_string(),
        }
    };
    assert!(
        e.contains("CRC mismatch") && e.contains("topic /twist") && e.contains("after log time"),
        "{e}"
    );
}

#[test]
fn an_existing_output_is_refused_and_an_unfinished_one_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out");
    twist_bag(&path, 3);
    let e = BagWriter::create(&path).err().unwrap().to_string();
    assert!(e.contains("exists already"), "{e}");
    let other = dir.path().join("other");
    {
        let mut w = BagWriter::create(&other).unwrap();
        w.add_topic("/x", "std_msgs/msg/Empty", b"").unwrap();
        // Dropped without finish: an error on the way.
    }
    assert!(!other.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "only the finished bag is there");
}
