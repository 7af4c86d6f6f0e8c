//! Fuzz the OBJ reader: any bytes must give a mesh or an error, never a panic, hang or huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tssr_mesh::io::{parse_mesh, Format};

fuzz_target!(|data: &[u8]| {
    let _ = parse_mesh(data, Format::Obj, None);
});
