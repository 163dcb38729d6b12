//! The station split over a network (paper Fig. 4's deployment modes): a render server
//! runs the whole station and a thin client at the artwork sends its devices' bytes and
//! shows the frames (docs/station.md, "Render server and thin client").
//!
//! - [`wire`]: the link's byte format (length-prefixed messages, errors with offsets);
//! - [`server`]: `station --serve` — sessions one client at a time, inputs stamped on
//!   arrival into the one perception pipeline, frames through a one-frame mailbox;
//! - [`client`]: `station --connect` — inputs out, frames in, end-to-end latency and
//!   jitter measured on the client's own clock.

pub mod client;
pub mod server;
pub mod wire;

#[cfg(test)]
mod tests;
