//! How the controller is reached: `direct` (controller-core called in the loop, no bus),
//! `memory` (the firmware application on an in-memory bus, in lockstep), `socketcan` (a
//! controller node on a real or virtual CAN interface). The bus transports share `crate::rig`.

pub mod commission;
pub mod direct;
pub mod link;
pub mod memory;
#[cfg(target_os = "linux")]
pub mod socketcan;

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use crate::record::Keep;
    use crate::report::Pacing;
    use crate::scenario::{optional_tables, set_dotted, valid_example, Scenario};
    use crate::transport::{direct, socketcan};

    /// Every member a scenario can set that some transport may not carry out: each optional
    /// table (every fault table, a goal, velocity mode), each link rate, each bus key off its
    /// default, the CiA 402 profile, the lost-controller reaction and each outcome; with the
    /// name a refusal must give.
    fn members() -> Vec<(String, String, String)> {
        let mut out: Vec<(String, String, String)> = optional_tables()
            .into_iter()
            .map(|(key, example)| {
                let shown = match key {
                    "goal" | "teleop" => format!("[{key}]"),
                    _ => key.to_string(),
                };
                let mut file = toml::Table::new();
                let table = toml::Value::Table(valid_example(example));
                set_dotted(&mut file, key, table).unwrap();
                (key.to_string(), toml::to_string(&file).unwrap(), shown)
            })
            .collect();
        let mut add = |key: &str, text: String, shown: &str| {
            out.push((key.into(), text, shown.into()));
        };
        for rate in ["drop_rate", "corrupt_rate", "latency_s", "jitter_s"] {
            let key = format!("faults.{rate}");
            add(&key, format!("[faults]\n{rate} = 0.01\n"), &key);
        }
        for (k, v) in [
            ("bitrate_bps", "500000.0"),
            ("pose_rate_hz", "50.0"),
            ("pose_latency_s", "0.003"),
            ("drive_watchdog_s", "0.01"),
        ] {
            let key = format!("bus.{k}");
            add(&key, format!("[bus]\n{k} = {v}\n"), &key);
        }
        add(
            "drive_profile",
            "drive_profile = \"cia402\"\n".into(),
            "drive_profile",
        );
        add(
            "on_lost_controller",
            "drive_profile = \"cia402\"\non_lost_controller = \"torque-off\"\n".into(),
            "on_lost_controller",
        );
        for e in ["track", "arrive", "underrun-stop", "deadman-stop"] {
            add(
                &format!("expect {e}"),
                format!("expect = \"{e}\"\n"),
                "expect",
            );
        }
        out
    }

    /// Every member above on each transport that may not carry it out: the direct transport
    /// refuses all but the friction patch (a fault of the world, which it runs); SocketCAN
    /// refuses what only the in-memory bus models, what the node's master configures and the
    /// one outcome it cannot see, and takes the rest as far as opening its interface. Each
    /// refusal names the member and the transport. A member added later is refused on
    /// direct until the transport learns it, and must be classed here for SocketCAN.
    #[test]
    fn every_member_is_carried_out_or_refused_by_name_on_every_transport() {
        const DIRECT_RUNS: [&str; 2] = ["faults.patch", "expect track"];
        const SOCKETCAN_REFUSES: [&str; 7] = [
            "faults.controller_dead",
            "faults.controller_tx_refused",
            "faults.latency_s",
            "faults.jitter_s",
            "bus.bitrate_bps",
            "on_lost_controller",
            "expect underrun-stop",
        ];
        let members = members();
        assert!(members.len() >= 30, "{} members", members.len());
        for (key, text, shown) in members {
            let text = format!("duration_s = 3.0\n{text}");
            let sc = Scenario::from_toml(&text, "paper-circle")
                .or_else(|_| {
                    let cia = format!("drive_profile = \"cia402\"\n{text}");
                    Scenario::from_toml(&cia, "paper-circle")
                })
                .unwrap_or_else(|e| panic!("{key}: {e}"));
            match direct::simulate(&sc, |_| {}) {
                Ok(_) => assert!(DIRECT_RUNS.contains(&key.as_str()), "{key} ran direct"),
                Err(e) => {
                    let e = e.to_string();
                    assert!(!DIRECT_RUNS.contains(&key.as_str()), "{key}: {e}");
                    assert!(
                        e.contains(&shown) && e.contains("--transport direct"),
                        "{key}: {e}"
                    );
                }
            }
            // no such interface: a member taken gets as far as opening it
            let ifaces = ["hilsim-none0", "hilsim-none1"];
            let ifaces = &ifaces[..socketcan::buses_of(sc.drive_profile).len()];
            let e = match socketcan::simulate_socket(
                &sc,
                ifaces,
                Pacing::Lockstep,
                &Keep::default(),
                |_| {},
            ) {
                Ok(_) => panic!("{key}: ran on an interface that does not exist"),
                Err(e) => e.to_string(),
            };
            if SOCKETCAN_REFUSES.contains(&key.as_str()) {
                assert!(
                    e.contains(&shown) && e.contains("over SocketCAN"),
                    "{key}: {e}"
                );
            } else {
                assert!(
                    e.contains("hilsim-none0") && !e.contains("cannot carry out"),
                    "{key}: {e}"
                );
            }
        }
    }
}
