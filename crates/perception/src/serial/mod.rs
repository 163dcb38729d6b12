//! Serial IMU and force-sensor protocols. Decoders are streaming (feed any chunking of
//! the byte stream), resynchronise after garbage and count what they drop.

pub mod selvedge;
pub mod witmotion;

pub use selvedge::{SelvedgeDecoder, SelvedgeSample, SelvedgeStats};
pub use witmotion::{WitmotionDecoder, WitmotionPacket, WitmotionStats};
