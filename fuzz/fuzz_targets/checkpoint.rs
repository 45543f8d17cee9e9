//! The checkpoint reader (`checkpoint.json`, what `maple train --resume` reads).
//!
//! Each input is read as the whole file and as a payload behind a valid
//! header (past the checksum, into the JSON reader). Properties: no panic; a
//! checkpoint that reads is written back as bytes that read to the same bytes
//! again.
#![no_main]

use libfuzzer_sys::fuzz_target;
use maple_core::maple::checkpoint::{frame_for_fuzzing, parse_for_fuzzing};

fn read(bytes: &[u8]) {
    if let Ok(written) = parse_for_fuzzing(bytes) {
        let again = parse_for_fuzzing(&written).expect("a written checkpoint reads");
        assert_eq!(
            again, written,
            "a read checkpoint is written back unchanged"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    read(data);
    read(&frame_for_fuzzing(data));
});
