//! selvedge-display: what the visitor sees. For now the headless output path: a rendered
//! view written as a PNG. The wgpu renderer and the station window live here too as they
//! arrive (DESIGN §6).
//!
//! Depends on `selvedge-core`'s model types, read-only; never on `selvedge-perception`.

pub mod headless;
