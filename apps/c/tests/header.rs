//! The checked-in header `include/vislink.h` is what cbindgen makes of the crate today.
//! `VISLINK_BLESS=1 cargo test -p vislink-c --test c header` rewrites it.

use std::path::PathBuf;

const REFRESH: &str = "VISLINK_BLESS=1 cargo test -p vislink-c --test c header";

#[test]
fn the_checked_in_header_is_up_to_date() {
    let crate_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let header = crate_dir.join("../../include/vislink.h");
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml"))
        .expect("apps/c/cbindgen.toml is readable");
    let bindings = cbindgen::Builder::new()
        .with_crate(&crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).expect("the header is UTF-8");
    if std::env::var_os("VISLINK_BLESS").is_some() {
        std::fs::write(&header, &generated).expect("include/vislink.h is writable");
        return;
    }
    let checked_in = std::fs::read_to_string(&header).unwrap_or_default();
    assert!(
        checked_in == generated,
        "include/vislink.h is stale (or missing): the C ABI changed. Regenerate it with\n    \
         {REFRESH}\nand commit it."
    );
}
