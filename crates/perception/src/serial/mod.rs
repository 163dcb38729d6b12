//! Serial IMU and force-sensor protocols. Decoders are streaming (feed any chunking of
//! the byte stream), resynchronise after garbage and count what they drop.

pub mod witmotion;

pub use witmotion::{WitmotionDecoder, WitmotionPacket, WitmotionStats};
