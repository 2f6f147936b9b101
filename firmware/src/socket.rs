//! Opening a SocketCAN interface for a fixed-rate loop (the Linux twin and the simulator):
//! non-blocking, with an error that says what is wrong and what to do.

use std::format;
use std::string::{String, ToString};

use socketcan::{CanSocket, Socket};

/// Opens `iface` non-blocking; the error names the interface and how to get one.
pub fn open(iface: &str) -> Result<CanSocket, String> {
    let socket = CanSocket::open(iface).map_err(|e| {
        let hint = match e.raw_os_error() {
            Some(libc::ENODEV) => format!(
                "no such interface; create a virtual one with `ip link add dev {iface} type vcan && ip link set up {iface}`"
            ),
            Some(libc::EAFNOSUPPORT) => {
                "this kernel has no SocketCAN support (load can, can-raw and vcan)".to_string()
            }
            _ => "is the interface up?".to_string(),
        };
        format!("cannot open CAN interface `{iface}`: {e}: {hint}")
    })?;
    socket
        .set_nonblocking(true)
        .map_err(|e| format!("cannot make `{iface}` non-blocking: {e}"))?;
    Ok(socket)
}
