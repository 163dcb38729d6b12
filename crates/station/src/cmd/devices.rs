//! `selvedge devices`: the HID devices and serial ports attached, as the real drivers see
//! them (ids, strings, usages, whether a HID device is a multitouch digitizer and with how
//! many contact slots), so a curator can pick the `--hid` / `--serial` path to record.

use anyhow::Result;
use clap::Args;
use selvedge_perception::drivers::{list_devices, DeviceList};

use crate::output::print_json;

/// Arguments of `selvedge devices`.
#[derive(Args, Debug, Clone)]
pub struct DevicesArgs {
    /// Print one JSON document: {"hid": [...], "hid_error", "serial": [...], "serial_error"}.
    #[arg(long)]
    json: bool,
}

/// Runs the command. Enumeration failures are reported in the output, not as an error.
pub fn run(a: DevicesArgs) -> Result<()> {
    let list = list_devices();
    if a.json {
        return print_json(&list);
    }
    print!("{}", text(&list));
    Ok(())
}

fn text(list: &DeviceList) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("HID devices:\n");
    if let Some(e) = &list.hid_error {
        let _ = writeln!(s, "  (not listed: {e})");
    } else if list.hid.is_empty() {
        s.push_str("  (none)\n");
    }
    for d in &list.hid {
        let name = d.product.as_deref().unwrap_or("?");
        let _ = write!(
            s,
            "  {}  {:04x}:{:04x}  {}  \"{}\"  usage {:#06x}:{:#06x}",
            d.path, d.vendor_id, d.product_id, d.bus, name, d.usage_page, d.usage
        );
        match (d.multitouch, d.contact_slots, &d.descriptor_error) {
            (Some(true), Some(n), _) => {
                let _ = write!(s, "  multitouch, {n} contact slots");
            }
            (Some(true), None, _) => s.push_str("  multitouch"),
            (Some(false), _, _) => s.push_str("  not multitouch"),
            (None, _, Some(e)) => {
                let _ = write!(s, "  descriptor unreadable: {e}");
            }
            (None, _, None) => {}
        }
        s.push('\n');
    }
    s.push_str("Serial ports:\n");
    if let Some(e) = &list.serial_error {
        let _ = writeln!(s, "  (not listed: {e})");
    } else if list.serial.is_empty() {
        s.push_str("  (none)\n");
    }
    for p in &list.serial {
        let _ = write!(s, "  {}  {}", p.path, p.port_type);
        if let (Some(v), Some(pid)) = (p.vendor_id, p.product_id) {
            let _ = write!(s, "  {v:04x}:{pid:04x}");
        }
        if let Some(name) = &p.product {
            let _ = write!(s, "  \"{name}\"");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use selvedge_perception::drivers::{HidDeviceEntry, SerialPortEntry};

    #[test]
    fn text_lists_devices_and_errors() {
        let list = DeviceList {
            hid: vec![HidDeviceEntry {
                path: "/dev/hidraw2".into(),
                vendor_id: 0x2808,
                product_id: 0x1015,
                bus: "i2c".into(),
                linux_bus: Some(0x18),
                manufacturer: None,
                product: Some("FTS3528".into()),
                usage_page: 0x0d,
                usage: 0x04,
                usages: vec![[0x0d, 0x04]],
                descriptor_len: Some(600),
                multitouch: Some(true),
                contact_slots: Some(4),
                descriptor_error: None,
            }],
            hid_error: None,
            serial: vec![],
            serial_error: Some("serial enumeration failed: /sys/class/tty: No such file".into()),
        };
        let t = text(&list);
        assert!(
            t.contains("/dev/hidraw2  2808:1015  i2c  \"FTS3528\"  usage 0x000d:0x0004  multitouch, 4 contact slots"),
            "{t}"
        );
        assert!(t.contains("(not listed: serial enumeration failed"), "{t}");
        let list = DeviceList {
            serial: vec![SerialPortEntry {
                path: "/dev/ttyUSB0".into(),
                port_type: "usb".into(),
                vendor_id: Some(0x1a86),
                product_id: Some(0x7523),
                manufacturer: None,
                product: Some("USB Serial".into()),
                serial_number: None,
            }],
            ..DeviceList::default()
        };
        let t = text(&list);
        assert!(t.contains("HID devices:\n  (none)\n"), "{t}");
        assert!(t.contains("/dev/ttyUSB0  usb  1a86:7523  \"USB Serial\""), "{t}");
    }
}
