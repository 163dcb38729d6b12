//! HID: the generic report-descriptor parser ([`descriptor`]) and the multitouch
//! digitizer layout and decoder built on it ([`multitouch`]).

pub mod descriptor;
pub mod multitouch;

pub use descriptor::{DescriptorError, Field, ReportDescriptor, ReportKind};
pub use multitouch::{ContactValues, DecodeError, MultitouchLayout, TouchReport, TouchReportLayout};

#[cfg(test)]
mod tests;
