//! The node as a host runs it, in one thread: the App (the control task) and its object
//! dictionary ([`Server`], a task below it on the board), one after the other in each period.
//! The board wires the same calls across its two tasks (`main.rs`): the receive task routes
//! the SDO requests to the dictionary, and the control task only sends its frames and copies
//! the pending set at a start of tracking.

use crate::mission::Routes;
use crate::od::{Server, Source, View, SDO_REQUEST_ID};
use crate::{App, AppConfig, Outbox};
use embedded_can::{Frame, Id};

/// The App, its dictionary and the route buffers they share.
pub struct Node {
    pub app: App,
    pub od: Server,
    pub routes: Routes,
    /// The App's last view, where it writes the next.
    view: View,
}

impl Node {
    /// The node of a configuration, its set from `source`, on `hardware` (0x1009).
    pub fn new(config: AppConfig, source: Source, hardware: &'static str) -> Self {
        Self {
            app: App::new(config),
            od: Server::new(config.params, source, hardware),
            routes: Routes::new(),
            view: View::BOOT,
        }
    }

    /// A received frame, to the dictionary if it is an SDO request on the node's channel, else
    /// to the App.
    pub fn on_frame(&mut self, frame: &impl Frame) {
        if matches!(frame.id(), Id::Standard(id) if id.as_raw() == SDO_REQUEST_ID) {
            self.od.on_request(self.app.ticks(), frame.data());
        } else {
            self.app.on_frame(frame);
        }
    }

    /// One period: the App's tick (with the pending set when it may start tracking), then the
    /// dictionary's turn: what the App now is, its next frame (the link health, the 10 Hz
    /// status, an SDO answer) and its pending set published. A job the dictionary leaves ([`Server::take_job`]) is
    /// the caller's, as the dictionary task's on the board.
    pub fn tick_into(&mut self, out: &mut Outbox) {
        if self.app.wants_set() {
            self.app.offer_set(self.od.published());
        }
        self.app.tick_into(out, &mut self.routes);
        if self.app.view_into(&mut self.view) {
            self.od.observe(&self.view);
        }
        if let Some(status) = self.app.status() {
            self.od.send_status(status);
        }
        if self.app.relay_free() {
            if let Some(frame) = self.od.serve(self.app.ticks(), &mut self.routes) {
                self.app.relay(frame);
            }
        }
        self.od.publish();
    }

    /// [`Node::tick_into`] into a new outbox.
    pub fn tick(&mut self) -> Outbox {
        let mut out = Outbox::default();
        self.tick_into(&mut out);
        out
    }
}
