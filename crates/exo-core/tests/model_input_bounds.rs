//! Input that would exhaust the stack, the memory or the patience of the loader is refused
//! before the XML parser sees it.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::time::{Duration, Instant};

use exo_core::model::{LegModel, ModelError, MAX_URDF_BYTES, MAX_XML_DEPTH};

#[test]
fn twenty_thousand_nested_elements_are_refused_without_a_stack_overflow() {
    let depth = 20_000;
    let text = format!("<robot name=\"deep\">\n{}{}</robot>", "<a>".repeat(depth), "</a>".repeat(depth));
    // A small stack: recursing once per level before the refusal would overflow it.
    let e = std::thread::Builder::new()
        .stack_size(128 * 1024)
        .spawn(move || LegModel::from_urdf_str(&text).unwrap_err())
        .unwrap()
        .join()
        .unwrap();
    assert!(matches!(e, ModelError::TooDeep { limit: MAX_XML_DEPTH, line: 2 }), "{e:?}");
    assert_eq!(e.to_string(), format!("URDF elements nest deeper than the limit of {MAX_XML_DEPTH} levels at line 2"));
}

#[test]
fn nesting_up_to_the_cap_reaches_the_parser() {
    // Exactly at the cap: not refused for depth (but not a URDF either).
    let depth = MAX_XML_DEPTH - 1;
    let text = format!("<robot name=\"r\">{}{}</robot>", "<a>".repeat(depth), "</a>".repeat(depth));
    let e = LegModel::from_urdf_str(&text).unwrap_err();
    assert!(!matches!(e, ModelError::TooDeep { .. }), "{e}");
}

#[test]
fn comments_cdata_instructions_quotes_and_self_closing_tags_open_no_element() {
    let n = 2 * MAX_XML_DEPTH;
    let opened_not = [
        "<!-- <a> -->".repeat(n),
        "<![CDATA[<a>]]>".repeat(n),
        "<?pi <a> ?>".repeat(n),
        "<a/>".repeat(n),
        "<a b='>'/>".repeat(n),
        "<a b=\"/>\"></a>".repeat(n),
    ];
    for filler in opened_not {
        let text = common::template_urdf().replacen("<link name=\"thigh\"/>", &format!("<link name=\"thigh\"/>{filler}"), 1);
        let text = format!("<!DOCTYPE robot [ <!ENTITY x \"<a>\"> ]>\n{text}");
        // urdf-rs may or may not accept the filler; the depth scan must not refuse it.
        if let Err(e) = LegModel::from_urdf_str(&text) {
            assert!(!matches!(e, ModelError::TooDeep { .. }), "{e} for {filler:.40}");
        }
    }
}

#[test]
fn a_urdf_larger_than_the_cap_is_refused() {
    let template = common::template_urdf();
    let padding = " ".repeat(MAX_URDF_BYTES + 1 - template.len());
    let text = format!("{template}{padding}");
    let e = LegModel::from_urdf_str(&text).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("URDF text is {} bytes, more than the limit of {MAX_URDF_BYTES} bytes", MAX_URDF_BYTES + 1)
    );
    // The same as a file, refused from its size alone.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.urdf");
    std::fs::write(&path, &text).unwrap();
    let e = LegModel::from_urdf_file(&path).unwrap_err();
    assert_eq!(e.to_string(), format!("URDF file {} is larger than the limit of {MAX_URDF_BYTES} bytes", path.display()));
    // One byte less is within the cap (and the trailing whitespace is harmless).
    LegModel::from_urdf_str(&text[..MAX_URDF_BYTES]).unwrap();
}

#[cfg(unix)]
#[test]
fn dev_zero_is_refused() {
    let started = Instant::now();
    let e = LegModel::from_urdf_file("/dev/zero").unwrap_err();
    assert!(matches!(e, ModelError::NotAFile { .. }), "{e:?}");
    assert_eq!(e.to_string(), "URDF path /dev/zero is not a regular file (character device)");
    assert!(started.elapsed() < Duration::from_secs(5));
}

#[test]
fn a_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = LegModel::from_urdf_file(dir.path()).unwrap_err();
    assert_eq!(e.to_string(), format!("URDF path {} is not a regular file (directory)", dir.path().display()));
}

#[cfg(unix)]
#[test]
fn a_fifo_is_refused_without_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("leg.urdf");
    let status = std::process::Command::new("mkfifo").arg(&path).status().unwrap();
    assert!(status.success());
    // Opening a FIFO blocks until a writer comes, so load it in a thread and wait with a timeout.
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.clone();
    std::thread::spawn(move || tx.send(LegModel::from_urdf_file(&p).map(|_| ())));
    let result = rx.recv_timeout(Duration::from_secs(10));
    if result.is_err() {
        // Unblock the stuck reader before failing, so the test process can exit.
        let _ = std::fs::OpenOptions::new().write(true).open(&path);
    }
    let e = result.expect("loading a FIFO hung").unwrap_err();
    assert_eq!(e.to_string(), format!("URDF path {} is not a regular file (FIFO)", path.display()));
}

#[test]
fn a_regular_file_still_loads() {
    let model = LegModel::from_urdf_file(common::fixture("lower_limb.urdf")).unwrap();
    assert_eq!(model.nq(), 5);
}

#[test]
fn the_bounds_are_checked_for_callers_that_parse_themselves() {
    let depth = MAX_XML_DEPTH + 1;
    let text = format!("<robot name=\"deep\">{}{}</robot>", "<a>".repeat(depth), "</a>".repeat(depth));
    let e = exo_core::model::check_urdf_text(&text).unwrap_err();
    assert!(matches!(e, ModelError::TooDeep { line: 1, .. }), "{e:?}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("deep.urdf");
    std::fs::write(&path, &text).unwrap();
    let e = exo_core::model::read_urdf_file(&path).unwrap_err();
    assert!(matches!(e, ModelError::TooDeep { .. }), "{e:?}");
    let template = exo_core::model::read_urdf_file(&common::fixture("lower_limb.urdf")).unwrap();
    assert_eq!(template, common::template_urdf());
}
