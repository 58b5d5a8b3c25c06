//! Online tuning: the controller process serves `amb/<instance>/tune`
//! (iceoryx2 request-response); `amb tune`, the panel and tests are its
//! clients. Parameters are named by their controller-file keys
//! (`axis.x1.kp_a_per_m`, `radial.filter[0].freq_hz`, ...; see
//! `amb_control::tunable`). The server checks a request against the same
//! ranges as the controller file and applies it whole or not at all.
use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;

use crate::service::{self, io_err, open_err, TapError};
use crate::{get_str, put_str};

/// Length of a key, bytes.
pub const KEY_LEN: usize = 64;
/// Most keys one request sets.
pub const MAX_SET: usize = 16;
/// Most values one response lists (the whole live set).
pub const MAX_VALUES: usize = 160;
/// Length of a response's message, bytes.
pub const MESSAGE_LEN: usize = 2048;
/// Length of a response's text (the controller file), bytes.
pub const TEXT_LEN: usize = 32 * 1024;

/// One key and its value (in the key's unit); in a response to
/// [`TuneOp::Get`] also its unit and allowed range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct TuneEntry {
    /// The controller-file key (zero-padded UTF-8).
    pub key: [u8; KEY_LEN],
    /// The value.
    pub value: f64,
    /// Smallest allowed value (NaN: not given).
    pub min: f64,
    /// Largest allowed value (NaN: not given).
    pub max: f64,
    /// The unit (zero-padded UTF-8; empty: not given).
    pub unit: [u8; 16],
}

impl Default for TuneEntry {
    fn default() -> Self {
        Self {
            key: [0; KEY_LEN],
            value: 0.0,
            min: f64::NAN,
            max: f64::NAN,
            unit: [0; 16],
        }
    }
}

/// A tunable parameter as a response lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct TuneValue {
    /// The controller-file key.
    pub key: String,
    /// The value, in `unit`.
    pub value: f64,
    /// The unit (empty: not given).
    pub unit: String,
    /// Allowed range (NaN: not given).
    pub min: f64,
    /// See `min`.
    pub max: f64,
}

impl TuneEntry {
    /// `key = value`.
    pub fn new(key: &str, value: f64) -> Self {
        Self {
            key: put_str(key),
            value,
            ..Default::default()
        }
    }

    /// The entry of `v`.
    pub fn of(v: &TuneValue) -> Self {
        Self {
            key: put_str(&v.key),
            value: v.value,
            min: v.min,
            max: v.max,
            unit: put_str(&v.unit),
        }
    }

    /// The entry as a [`TuneValue`].
    pub fn value(&self) -> TuneValue {
        TuneValue {
            key: self.key(),
            value: self.value,
            unit: get_str(&self.unit),
            min: self.min,
            max: self.max,
        }
    }

    /// The key.
    pub fn key(&self) -> String {
        get_str(&self.key)
    }
}

/// What a request asks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum TuneOp {
    /// Set the request's entries (all or none).
    Set = 1,
    /// Read the live parameter set: every tunable key and value, and the
    /// whole set as a controller file.
    Get = 2,
}

/// A tuning request.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct TuneRequest {
    /// [`TuneOp`] code.
    pub op: u32,
    /// Entries used.
    pub count: u32,
    /// The keys to set and their values.
    pub entries: [TuneEntry; MAX_SET],
}

impl Default for TuneRequest {
    fn default() -> Self {
        Self {
            op: TuneOp::Get as u32,
            count: 0,
            entries: [TuneEntry::default(); MAX_SET],
        }
    }
}

impl TuneRequest {
    /// A request setting `pairs` (at most [`MAX_SET`]).
    pub fn set(pairs: &[(String, f64)]) -> Result<Self, String> {
        if pairs.is_empty() || pairs.len() > MAX_SET {
            return Err(format!(
                "{} parameters given; one request sets 1 ..= {MAX_SET}",
                pairs.len()
            ));
        }
        let mut r = Self {
            op: TuneOp::Set as u32,
            count: pairs.len() as u32,
            ..Default::default()
        };
        for (e, (k, v)) in r.entries.iter_mut().zip(pairs) {
            if k.len() >= KEY_LEN {
                return Err(format!(
                    "key {:?}... is {} bytes long; keys have at most {}",
                    &k[..k.char_indices().nth(40).map_or(k.len(), |(i, _)| i)],
                    k.len(),
                    KEY_LEN - 1
                ));
            }
            *e = TuneEntry::new(k, *v);
        }
        Ok(r)
    }

    /// The request's entries.
    pub fn pairs(&self) -> Vec<(String, f64)> {
        self.entries[..(self.count as usize).min(MAX_SET)]
            .iter()
            .map(|e| (e.key(), e.value))
            .collect()
    }
}

/// The answer's status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum TuneStatus {
    /// Done: applied at `applied_tick` (set), or the values (get).
    Ok = 0,
    /// Refused (an unknown key, a value out of range): nothing changed;
    /// the message names the key, the value and the allowed range.
    Refused = 1,
    /// Not applied for another reason (the loop ended): nothing changed.
    Failed = 2,
}

/// The answer to a [`TuneRequest`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct TuneResponse {
    /// [`TuneStatus`] code.
    pub status: u32,
    /// Values listed.
    pub count: u32,
    /// Set: the tick (the sample answered) from which the new set applied.
    pub applied_tick: u64,
    /// Get: every tunable key of the live set and its value; set: the
    /// changed keys and their new values.
    pub values: [TuneEntry; MAX_VALUES],
    /// Bytes of `message` used.
    pub message_len: u32,
    /// Bytes of `text` used.
    pub text_len: u32,
    /// What was done or why not.
    pub message: [u8; MESSAGE_LEN],
    /// Get: the live set as a complete controller file.
    pub text: [u8; TEXT_LEN],
}

impl Default for TuneResponse {
    fn default() -> Self {
        Self {
            status: TuneStatus::Failed as u32,
            count: 0,
            applied_tick: 0,
            values: [TuneEntry::default(); MAX_VALUES],
            message_len: 0,
            text_len: 0,
            message: [0; MESSAGE_LEN],
            text: [0; TEXT_LEN],
        }
    }
}

impl TuneResponse {
    /// A response with `status` and `message`.
    pub fn new(status: TuneStatus, message: &str) -> Self {
        let mut r = Self {
            status: status as u32,
            ..Default::default()
        };
        r.set_message(message);
        r
    }

    /// Sets the message (cut to [`MESSAGE_LEN`]).
    pub fn set_message(&mut self, m: &str) {
        self.message = put_str(m);
        self.message_len = m.len().min(MESSAGE_LEN) as u32;
    }

    /// Sets the text; an error if it does not fit.
    pub fn set_text(&mut self, t: &str) -> Result<(), String> {
        if t.len() > TEXT_LEN {
            return Err(format!(
                "the controller file is {} bytes; a response carries {TEXT_LEN}",
                t.len()
            ));
        }
        self.text[..t.len()].copy_from_slice(t.as_bytes());
        self.text_len = t.len() as u32;
        Ok(())
    }

    /// Lists `values` (at most [`MAX_VALUES`]; an error if more).
    pub fn set_values(&mut self, values: &[TuneValue]) -> Result<(), String> {
        if values.len() > MAX_VALUES {
            return Err(format!(
                "{} values; a response lists {MAX_VALUES}",
                values.len()
            ));
        }
        for (e, v) in self.values.iter_mut().zip(values) {
            *e = TuneEntry::of(v);
        }
        self.count = values.len() as u32;
        Ok(())
    }

    /// The status (an unknown code reads as failed).
    pub fn status(&self) -> TuneStatus {
        match self.status {
            0 => TuneStatus::Ok,
            1 => TuneStatus::Refused,
            _ => TuneStatus::Failed,
        }
    }

    /// The message.
    pub fn message(&self) -> String {
        get_str(&self.message[..(self.message_len as usize).min(MESSAGE_LEN)])
    }

    /// The text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.text[..(self.text_len as usize).min(TEXT_LEN)]).into_owned()
    }

    /// The listed values.
    pub fn values(&self) -> Vec<TuneValue> {
        self.values[..(self.count as usize).min(MAX_VALUES)]
            .iter()
            .map(TuneEntry::value)
            .collect()
    }
}

// SAFETY: `#[repr(C)]`, `Copy`, integers, floats and byte arrays only; the
// type names carry a layout version.
unsafe impl ZeroCopySend for TuneRequest {
    unsafe fn type_name() -> &'static str {
        "amb::tap::TuneRequest/v1"
    }
}
// SAFETY: as above.
unsafe impl ZeroCopySend for TuneResponse {
    unsafe fn type_name() -> &'static str {
        "amb::tap::TuneResponse/v1"
    }
}

const LEAF: &str = "tune";

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    TuneRequest,
    (),
    TuneResponse,
    (),
>;

fn open_service(node: &Node<ipc::Service>, instance: &str) -> Result<Factory, TapError> {
    let n = service::name(instance, LEAF);
    let sn: ServiceName = n
        .as_str()
        .try_into()
        .map_err(|e| open_err(format!("iceoryx2 service name {n}"), e))?;
    node.service_builder(&sn)
        .request_response::<TuneRequest, TuneResponse>()
        .max_servers(1)
        .max_clients(8)
        .max_nodes(12)
        .max_active_requests_per_client(1)
        .max_response_buffer_size(1)
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(true)
        .open_or_create()
        .map_err(|e| open_err(format!("iceoryx2 service {n}"), e))
}

/// The controller process's end: answers tuning requests.
pub struct TuneServer {
    server: Server<ipc::Service, TuneRequest, (), TuneResponse, ()>,
    _service: Factory,
    _node: Node<ipc::Service>,
}

impl TuneServer {
    /// Opens the tuning service of `instance` (one server per instance).
    pub fn open(instance: &str) -> Result<Self, TapError> {
        let node = service::node("tune-server", instance)?;
        let svc = open_service(&node, instance)?;
        let server = svc.server_builder().create().map_err(|e| {
            open_err(
                format!("the tuning server of instance {instance:?}"),
                format!("{e:?} (another controller serves this instance)"),
            )
        })?;
        Ok(Self {
            server,
            _service: svc,
            _node: node,
        })
    }

    /// Answers every waiting request with `answer`; returns how many.
    pub fn poll(
        &mut self,
        mut answer: impl FnMut(&TuneRequest) -> TuneResponse,
    ) -> Result<usize, TapError> {
        let mut n = 0;
        while let Some(req) = self
            .server
            .receive()
            .map_err(|e| io_err("receiving a tuning request", e))?
        {
            let resp = answer(req.payload());
            // A client that went away meanwhile does not get it: fine.
            let _ = req.send_copy(resp);
            n += 1;
        }
        Ok(n)
    }
}

/// A tuning client (`amb tune`, the panel).
pub struct TuneClient {
    client: Client<ipc::Service, TuneRequest, (), TuneResponse, ()>,
    service: Factory,
    _node: Node<ipc::Service>,
    instance: String,
}

impl TuneClient {
    /// Opens a client of `instance`'s tuning service.
    pub fn open(instance: &str) -> Result<Self, TapError> {
        let node = service::node("tune-client", instance)?;
        let svc = open_service(&node, instance)?;
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| open_err(format!("a tuning client of instance {instance:?}"), e))?;
        Ok(Self {
            client,
            service: svc,
            _node: node,
            instance: instance.into(),
        })
    }

    /// Whether a controller serves the instance now.
    pub fn server_present(&self) -> bool {
        self.service.dynamic_config().number_of_servers() > 0
    }

    /// Sends `req` and waits up to `timeout` for the answer.
    pub fn request(
        &mut self,
        req: &TuneRequest,
        timeout: Duration,
    ) -> Result<TuneResponse, TapError> {
        if !self.server_present() {
            return Err(TapError::NoServer {
                instance: self.instance.clone(),
            });
        }
        let pending = self
            .client
            .send_copy(*req)
            .map_err(|e| io_err("sending a tuning request", e))?;
        let start = Instant::now();
        loop {
            if let Some(r) = pending
                .receive()
                .map_err(|e| io_err("receiving a tuning answer", e))?
            {
                return Ok(*r.payload());
            }
            if start.elapsed() >= timeout {
                return Err(TapError::Timeout {
                    instance: self.instance.clone(),
                    waited_s: timeout.as_secs_f64(),
                });
            }
            if !self.server_present() {
                return Err(TapError::NoServer {
                    instance: self.instance.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
