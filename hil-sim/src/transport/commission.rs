//! The in-process node commissioned as a tool does it on a bench, before the run: the
//! scenario's parameter set written over SDO as one DOMAIN (0x2100, a segmented download),
//! saved (0x1010, "save"), and the node restarted on its store. The run is then the node's
//! first from a boot with that set: its outputs equal those of a node built with the set
//! compiled in (tests/same-outputs.sh), and every in-process bus run goes through the SDO
//! server, the record's decoding, the store and the boot.

use crate::scenario::ScenarioError;
use can_protocol::canopen::sdo_segments as seg;
use can_protocol::canopen::SdoAbort;
use can_protocol::CanFrame;
use embassy_futures::block_on;
use embedded_can::{Frame, Id, StandardId};
use firmware::node::Node;
use firmware::od::{self, Source};
use firmware::params::{NodeParams, RECORD_MAX, TABLE};
use firmware::store::{self, SetStore};
use firmware::{AppConfig, Outbox};
use firmware_linux::flash::{ImageFlash, PAGE};
use serde::Serialize;

/// What commissioning took, reported beside the run (not part of its start-up).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Commissioning {
    /// The node's control periods from the first request to the last answer.
    pub periods: u64,
    /// Simulated time that took, s.
    pub duration_s: f64,
    /// SDO requests and answers exchanged.
    pub requests: u32,
    /// The record's bytes.
    pub record_bytes: usize,
}

/// A node waits this many periods for an answer before the run is refused.
const ANSWER_WITHIN: u64 = 2000;

/// Writes `set` into a node built with the compiled-in defaults (and `set`'s read-only rows,
/// which the build gives), saves it, restarts the node on its store: the set it boots with,
/// which must be `set`.
pub fn commission(set: &NodeParams) -> Result<(NodeParams, Commissioning), ScenarioError> {
    let base = NodeParams::DEFAULT.with_rows_of(set, firmware::params::Access::ReadOnly);
    let mut node = Node::new(AppConfig::from_params(&base), Source::Defaults, "hil-sim");
    let pages = 2;
    let mut store = SetStore::new(ImageFlash::erased(pages), 0..(pages * PAGE) as u32)
        .ok_or_else(|| ScenarioError("commissioning: the store's flash range".into()))?;
    let mut buf = [0; RECORD_MAX];
    let record = set.to_record(&mut buf).to_vec();
    let mut requests = vec![seg::initiate_download(od::SET, 0, &record)];
    requests.extend(seg::download_segments(&record));
    requests.push(seg::initiate_download(
        od::STORE,
        1,
        &od::SAVE.to_le_bytes(),
    ));
    let (request_id, answer_id) = (0x605, Id::Standard(sdo_id(0x585)?));
    let mut out = Outbox::default();
    let mut periods = 0u64;
    for (k, request) in requests.iter().enumerate() {
        let frame = CanFrame::new(sdo_id(request_id)?, request)
            .ok_or_else(|| ScenarioError("commissioning: an SDO frame".into()))?;
        let (answer, waited) = answer(&mut node, &mut store, &mut out, &frame, answer_id)
            .ok_or_else(|| {
                ScenarioError(format!(
                    "commissioning: no SDO answer to request {k} of {} within {ANSWER_WITHIN} periods",
                    requests.len()
                ))
            })?;
        periods += waited;
        if answer.first() == Some(&0x80) {
            let code = answer
                .get(4..8)
                .and_then(|b| b.try_into().ok())
                .map_or(0, u32::from_le_bytes);
            return Err(ScenarioError(format!(
                "commissioning: the node refused request {k} of {} ({})",
                requests.len(),
                SdoAbort::of_code(code)
            )));
        }
    }
    let (booted, source) = block_on(store::boot_set(&mut store, &base));
    booted_as_written(&booted, source, set)?;
    Ok((
        booted,
        Commissioning {
            periods,
            duration_s: periods as f64 * f64::from(set.dt),
            requests: requests.len() as u32,
            record_bytes: record.len(),
        },
    ))
}

/// The node's answer on `answer_id` to the request `frame`, and the periods it took, ticking
/// it and running its dictionary's job between periods; None when none came within
/// [`ANSWER_WITHIN`] periods.
fn answer(
    node: &mut Node,
    store: &mut SetStore<ImageFlash>,
    out: &mut Outbox,
    frame: &CanFrame,
    answer_id: Id,
) -> Option<(Vec<u8>, u64)> {
    node.on_frame(frame);
    for periods in 1..=ANSWER_WITHIN + 1 {
        node.tick_into(out);
        // the dictionary's job (decoding the set, saving it) between its periods, as the
        // board's dictionary task and firmware-host run it
        block_on(store::run_job(&mut node.od, store));
        if let Some(a) = out.frames().find(|f| f.id() == answer_id) {
            return Some((a.data().to_vec(), periods));
        }
    }
    None
}

/// Refused unless the node restarted on its store (`source`) with the set written, `set`:
/// the rows that differ, by key, when it did not.
fn booted_as_written(
    booted: &NodeParams,
    source: Source,
    set: &NodeParams,
) -> Result<(), ScenarioError> {
    let differ: Vec<String> = TABLE
        .iter()
        .filter(|r| (r.get)(booted).to_bits() != (r.get)(set).to_bits())
        .map(|r| format!("{} = {} (written {})", r.key, (r.get)(booted), (r.get)(set)))
        .collect();
    if source != Source::Stored || *booted != *set {
        return Err(ScenarioError(format!(
            "commissioning: the node restarted with {source:?}, not the scenario's set: {}",
            if differ.is_empty() {
                "a value outside the table differs".to_string()
            } else {
                differ.join(", ")
            }
        )));
    }
    Ok(())
}

fn sdo_id(raw: u16) -> Result<StandardId, ScenarioError> {
    StandardId::new(raw).ok_or_else(|| ScenarioError(format!("commissioning: ID {raw:#x}")))
}
