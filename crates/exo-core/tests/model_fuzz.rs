//! Random byte edits and truncations of the template URDF never make the loader panic.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::model::LegModel;
use proptest::prelude::*;

/// One edit of the text's bytes.
#[derive(Debug, Clone)]
enum Edit {
    /// Overwrite the byte at (position modulo length).
    Set(usize, u8),
    /// Insert a byte there.
    Insert(usize, u8),
    /// Remove the byte there.
    Remove(usize),
    /// Cut the text there.
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    // Mostly bytes that matter to XML and to numbers.
    let byte = prop_oneof![
        prop::sample::select(b"<>/\"'=!?-[] \n0123456789.eE+-naif".to_vec()),
        any::<u8>(),
    ];
    prop_oneof![
        4 => (any::<usize>(), byte.clone()).prop_map(|(p, b)| Edit::Set(p, b)),
        2 => (any::<usize>(), byte).prop_map(|(p, b)| Edit::Insert(p, b)),
        2 => any::<usize>().prop_map(Edit::Remove),
        1 => any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn apply(bytes: &mut Vec<u8>, edit: &Edit) {
    if bytes.is_empty() {
        return;
    }
    let at = |p: usize| p % bytes.len();
    match *edit {
        Edit::Set(p, b) => {
            let i = at(p);
            bytes[i] = b;
        }
        Edit::Insert(p, b) => {
            let i = at(p);
            bytes.insert(i, b);
        }
        Edit::Remove(p) => {
            let i = at(p);
            bytes.remove(i);
        }
        Edit::Truncate(p) => {
            let i = at(p);
            bytes.truncate(i);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn mutated_templates_load_or_fail_without_panicking(edits in prop::collection::vec(edit(), 1..8)) {
        let mut bytes = common::template_urdf().into_bytes();
        for e in &edits {
            apply(&mut bytes, e);
        }
        let text = String::from_utf8_lossy(&bytes);
        // Ok or Err are both fine; a panic fails the test.
        let _ = LegModel::from_urdf_str(&text);
    }
}
