//! Fuzzing the command line itself (proptest-driven, fixed seed, in the test command):
//! random argument vectors of every command, with flags known and unknown, values that are
//! huge, negative, non-finite, empty, non-UTF-8, thousands of bytes long or flags
//! themselves, and paths to the run's own inputs, to folders, to nothing.
//!
//! Properties: no panic; the exit code is 0, 1 or 2 (`vislink_cli::exit`); the message is
//! under 10 KB and holds no control character but line ends and tabs; no temporary file is
//! left; the inputs are never changed. Every path a case may write to is inside the case's
//! folder. A deeper run: `VISLINK_FUZZ_CASES=3000 cargo test --test integration fuzz_cli --
//! --nocapture`.

use crate::support::{self, case, counted};
use proptest::prelude::*;
use proptest::sample::select;
use std::ffi::OsString;
use std::path::Path;

const SETUP: &str = include_str!("../scenarios/replay-example/setup.toml");
const LOG: &str = include_str!("../scenarios/replay-example/log.csv");
const SCENARIO: &str = include_str!("../scenarios/four-points.toml");

/// What an argument may be, before it is placed in the case's folder.
#[derive(Debug, Clone)]
enum Token {
    /// Text as it is.
    Text(String),
    /// Bytes that are not UTF-8.
    Bytes(Vec<u8>),
    /// A path in the case's folder: `setup.toml`, `log.csv`, `scenario.toml`, `out.csv`, the
    /// folder itself, a missing subfolder's file, a non-UTF-8 name.
    Path(usize),
}

const PATHS: [&str; 7] = [
    "setup.toml",
    "log.csv",
    "scenario.toml",
    "out.csv",
    "",
    "missing/est.csv",
    "out-\u{fffd}.csv",
];

#[cfg(unix)]
fn non_utf8(bytes: &[u8]) -> OsString {
    use std::os::unix::ffi::OsStringExt;
    OsString::from_vec(bytes.to_vec())
}

#[cfg(not(unix))]
fn non_utf8(bytes: &[u8]) -> OsString {
    OsString::from(String::from_utf8_lossy(bytes).into_owned())
}

impl Token {
    fn resolve(&self, folder: &Path) -> OsString {
        match self {
            Token::Text(t) => t.into(),
            Token::Bytes(b) => non_utf8(b),
            Token::Path(i) => {
                let mut p = folder.as_os_str().to_owned();
                p.push("/");
                match PATHS[*i] {
                    "out-\u{fffd}.csv" => p.push(non_utf8(b"out-\xff.csv")),
                    name => p.push(name),
                }
                p
            }
        }
    }
}

/// A value a flag may get.
fn value() -> impl Strategy<Value = Token> {
    prop_oneof![
        3 => select(vec![
            "0", "1", "2", "-1", "10", "1e3", "nan", "inf", "", "-", "--", "4G", "1K", "0.5",
            "18446744073709551615", "99999999999999999999999", "rk4", "ekf", "ekf:exact",
            "exact", "bdf4", "nonsense", "paper", "noisy", "hold", "stop", "none", "1,2,5",
            "1,,2", "0.05,1e9", "1e-300", "-0", "x\0y", "\u{1b}[31m", "é", "--help",
            "--version", "--out", "--setup",
        ])
        .prop_map(|s| Token::Text(s.to_string())),
        1 => proptest::collection::vec(any::<u8>(), 0..12).prop_map(|mut b| {
            b.push(0xff);
            Token::Bytes(b)
        }),
        1 => (1usize..20_000).prop_map(|n| Token::Text("9".repeat(n))),
        3 => (0..PATHS.len()).prop_map(Token::Path),
    ]
}

/// A flag, known to some command or to none.
fn flag() -> impl Strategy<Value = &'static str> {
    select(vec![
        "--setup",
        "--log",
        "--scheme",
        "--substeps",
        "--bundled",
        "--baseline",
        "--seeds",
        "--lengths",
        "--max-memory",
        "--help",
        "--version",
        "--unknown",
        "-x",
        "--",
    ])
}

/// An argument vector: a command (or none, or a stray token), flags with values (`--out`
/// always with a path of the folder), bare tokens that are never `--out`.
fn arguments() -> impl Strategy<Value = Vec<Token>> {
    let command = select(vec![
        "", "simulate", "replay", "blackout", "noise", "help", "simulat",
    ]);
    let item = prop_oneof![
        3 => (flag(), value()).prop_map(|(f, v)| vec![Token::Text(f.into()), v]),
        2 => (0..PATHS.len()).prop_map(|i| vec![Token::Text("--out".into()), Token::Path(i)]),
        1 => value().prop_filter("a bare --out takes any next token as its path", |v| {
            !matches!(v, Token::Text(t) if t.starts_with("--out"))
        }).prop_map(|v| vec![v]),
    ];
    (command, proptest::collection::vec(item, 0..6)).prop_map(|(command, items)| {
        let mut args = Vec::new();
        if !command.is_empty() {
            args.push(Token::Text(command.into()));
        }
        args.extend(items.into_iter().flatten());
        args
    })
}

/// Keeps the studies short: `noise` over one seed, `blackout` over one length, unless the
/// case gives its own.
fn short(mut args: Vec<OsString>) -> Vec<OsString> {
    let has = |args: &[OsString], flag: &str| args.iter().any(|a| a.to_str() == Some(flag));
    if args.first().and_then(|a| a.to_str()) == Some("noise") && !has(&args, "--seeds") {
        args.extend(["--seeds".into(), "1".into()]);
    }
    if args.first().and_then(|a| a.to_str()) == Some("blackout") && !has(&args, "--lengths") {
        args.extend(["--lengths".into(), "1".into()]);
    }
    args
}

fn check(args: &[Token]) -> Result<(), TestCaseError> {
    let folder = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
    let dir = folder.path();
    for (name, text) in [
        ("setup.toml", SETUP),
        ("log.csv", LOG),
        ("scenario.toml", SCENARIO),
    ] {
        std::fs::write(dir.join(name), text).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }
    let argv = short(args.iter().map(|t| t.resolve(dir)).collect());
    let mut out = Vec::new();
    let (code, message) = vislink_cli::exit(vislink_cli::run(argv.clone(), &mut out));
    prop_assert!(matches!(code, 0..=2), "{:?}: code {}", argv, code);
    prop_assert!(
        message.len() < 10 * 1024,
        "{:?}: {} bytes of message",
        argv,
        message.len()
    );
    prop_assert!(
        message
            .chars()
            .all(|c| !c.is_control() || c == '\n' || c == '\t'),
        "{:?}: {:?}",
        argv,
        message
    );
    for (name, text) in [
        ("setup.toml", SETUP),
        ("log.csv", LOG),
        ("scenario.toml", SCENARIO),
    ] {
        let now = std::fs::read_to_string(dir.join(name)).unwrap_or_default();
        prop_assert!(now == text, "{:?}: {} changed", argv, name);
    }
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| TestCaseError::fail(e.to_string()))? {
            let entry = entry.map_err(|e| TestCaseError::fail(e.to_string()))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            prop_assert!(!name.ends_with(".tmp"), "{:?}: left {}", argv, name);
            if entry.path().is_dir() {
                stack.push(entry.path());
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(support::config(cases()))]

    fn argument_vector_cases(args in arguments()) {
        case();
        check(&args)?;
    }
}

#[test]
fn cli_survives_random_argument_vectors() {
    counted(
        "fuzz command line (random argument vectors)",
        argument_vector_cases,
    );
}

/// Cases per run: `VISLINK_FUZZ_CASES`, else 500.
fn cases() -> u32 {
    std::env::var("VISLINK_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(500)
}
