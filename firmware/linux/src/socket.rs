//! Opening a SocketCAN interface for a fixed-rate loop (the Linux twin and the simulator):
//! non-blocking, with an error that says what is wrong and what to do.

use socketcan::{CanSocket, Socket};

/// Longest Linux interface name (IFNAMSIZ less the terminating NUL).
pub const MAX_NAME_LEN: usize = 15;

/// `iface` as a Linux interface name: 1 to 15 bytes, no `/`, no whitespace.
pub fn check_name(iface: &str) -> Result<(), String> {
    let bad = iface.is_empty()
        || iface.len() > MAX_NAME_LEN
        || iface.contains('/')
        || iface.chars().any(char::is_whitespace);
    if bad {
        return Err(format!(
            "`{iface}`: a Linux interface name has 1 to {MAX_NAME_LEN} characters, without `/` or spaces"
        ));
    }
    Ok(())
}

/// Whether this kernel opens CAN_RAW sockets at all (`None` when the probe says nothing).
fn kernel_has_can() -> Option<bool> {
    // SAFETY: socket(2) with constant arguments; the descriptor is closed at once.
    let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
    if fd >= 0 {
        // SAFETY: `fd` is the descriptor just opened.
        unsafe { libc::close(fd) };
        return Some(true);
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => Some(false),
        _ => None,
    }
}

const NO_CAN: &str = "this kernel has no SocketCAN (it cannot open a CAN_RAW socket), so no CAN \
     interface, virtual or real, exists here: load the can, can_raw and vcan modules if the \
     kernel has them (`modprobe can_raw vcan`), or use a kernel built with CONFIG_CAN";

/// Opens `iface` non-blocking; the error names the interface and how to get one.
pub fn open(iface: &str) -> Result<CanSocket, String> {
    check_name(iface)?;
    let socket = CanSocket::open(iface).map_err(|e| {
        let hint = match (e.raw_os_error(), kernel_has_can()) {
            (_, Some(false)) => NO_CAN.to_string(),
            (Some(libc::ENODEV), _) => format!(
                "no such interface; create a virtual one with `ip link add dev {iface} type vcan && ip link set up {iface}`"
            ),
            _ => "is the interface up?".to_string(),
        };
        format!("cannot open CAN interface `{iface}`: {e}: {hint}")
    })?;
    socket
        .set_nonblocking(true)
        .map_err(|e| format!("cannot make `{iface}` non-blocking: {e}"))?;
    Ok(socket)
}
