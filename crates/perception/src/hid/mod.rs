//! HID: the generic report-descriptor parser ([`descriptor`]) and the multitouch
//! digitizer layout and decoder built on it ([`multitouch`]), and its inverse, the report
//! encoder ([`encode`]) the mock devices use; [`summary`] describes a descriptor for
//! people.

pub mod descriptor;
pub mod encode;
pub mod multitouch;
pub mod summary;

pub use descriptor::{DescriptorError, Field, ReportDescriptor, ReportKind};
pub use encode::{EncodeError, RangeCheck};
pub use multitouch::{ContactValues, DecodeError, MultitouchLayout, TouchReport, TouchReportLayout};
pub use summary::{usage_name, DescriptorSummary};

#[cfg(test)]
mod tests;
