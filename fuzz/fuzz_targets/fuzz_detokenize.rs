//! detokenize must never panic, whatever the ids, bin count and weld radius.
#![no_main]
use libfuzzer_sys::fuzz_target;
use tssr_mesh::tokenizer::{detokenize, DecodeOptions, Vocab};

fuzz_target!(|data: &[u8]| {
    let [b, w, rest @ ..] = data else { return };
    let bins = 2 + *b as u32 * 4; // 2..=1022
    let weld = (*w % 5) as u32;
    // Ids up to bins + 8: coordinates, the four specials and beyond.
    let ids: Vec<u32> = rest.chunks(2).map(|c| u16::from_le_bytes([c[0], *c.get(1).unwrap_or(&0)]) as u32 % (bins + 8)).collect();
    let mesh = detokenize(&ids, Vocab::new(bins).expect("bins in range"), &DecodeOptions { weld });
    assert!(mesh.num_faces() <= ids.len() / 9);
});
