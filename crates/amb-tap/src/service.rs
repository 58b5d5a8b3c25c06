//! Opening the side channel's iceoryx2 services: names under
//! `amb/<instance>/`, one quality of service for all (no safe overflow:
//! a full subscriber buffer drops the new sample, counted by sequence
//! numbers; no history), and the node each process opens them from.
use core::fmt::Debug;

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// A side-channel service could not be opened or used.
#[derive(Debug, thiserror::Error)]
pub enum TapError {
    /// A node, service or port could not be created.
    #[error("{what}: {reason}")]
    Open {
        /// What was being opened (names the service).
        what: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Sending or receiving failed.
    #[error("{what}: {reason}")]
    Io {
        /// What was being done.
        what: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// No controller process answers tuning requests on this instance.
    #[error("no controller answers tuning requests on instance {instance:?} (is `amb hil`/`amb-ctrl` running there, started with this instance?)")]
    NoServer {
        /// The instance asked.
        instance: String,
    },
    /// The controller did not answer in time.
    #[error("the controller of instance {instance:?} did not answer the tuning request within {waited_s:.1} s")]
    Timeout {
        /// The instance asked.
        instance: String,
        /// How long the request waited, s.
        waited_s: f64,
    },
}

pub(crate) fn open_err(what: impl Into<String>, e: impl Debug) -> TapError {
    TapError::Open {
        what: what.into(),
        reason: format!("{e:?}"),
    }
}

pub(crate) fn io_err(what: impl Into<String>, e: impl Debug) -> TapError {
    TapError::Io {
        what: what.into(),
        reason: format!("{e:?}"),
    }
}

/// The full service name of `leaf` (e.g. `tap/plant`) on `instance`.
pub fn name(instance: &str, leaf: &str) -> String {
    format!("amb/{instance}/{leaf}")
}

/// An iceoryx2 node for the side channel of `role` (e.g. `tap-plant`) on
/// `instance`; iceoryx2's signal handling is off (the binaries handle
/// SIGINT and SIGTERM) and its log is quiet unless `AMB_IOX_LOG` is set.
pub fn node(role: &str, instance: &str) -> Result<Node<ipc::Service>, TapError> {
    if std::env::var_os("AMB_IOX_LOG").is_none() {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
    }
    // Several front ends may run at once: the process id keeps names apart.
    let n = format!("amb-{role}-{instance}-{}", std::process::id());
    let nv: NodeName = n
        .as_str()
        .try_into()
        .map_err(|e| open_err(format!("iceoryx2 node name {n}"), e))?;
    let node = NodeBuilder::new()
        .name(&nv)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| open_err("iceoryx2 node", e))?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// Subscriber buffer of a telemetry or event service, samples: 1 s of
/// telemetry at 1 kHz, so a reader polling at 20 Hz loses nothing.
pub const SUBSCRIBER_BUFFER: usize = 1024;

/// Readers one service admits at once (panels, recorders, tests).
pub const MAX_READERS: usize = 8;

/// Opens (or creates) the publish-subscribe service `leaf` of `instance`.
pub fn pubsub<P: ZeroCopySend + Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    instance: &str,
    leaf: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, P, ()>,
    TapError,
> {
    let n = name(instance, leaf);
    let sn: ServiceName = n
        .as_str()
        .try_into()
        .map_err(|e| open_err(format!("iceoryx2 service name {n}"), e))?;
    node.service_builder(&sn)
        .publish_subscribe::<P>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(4)
        .max_subscribers(MAX_READERS)
        .max_nodes(MAX_READERS + 4)
        .open_or_create()
        .map_err(|e| {
            open_err(
                format!("iceoryx2 service {n}"),
                format!("{e:?} (a process of an incompatible build may hold it)"),
            )
        })
}

/// A publisher on `leaf` that never waits: a sample a full subscriber
/// cannot take is not delivered to it.
pub fn publisher<P: ZeroCopySend + Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    instance: &str,
    leaf: &str,
) -> Result<Publisher<ipc::Service, P, ()>, TapError> {
    publisher_of(&pubsub::<P>(node, instance, leaf)?, instance, leaf)
}

/// [`publisher`] on an opened service.
pub fn publisher_of<P: ZeroCopySend + Debug + Copy + 'static>(
    svc: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, P, ()>,
    instance: &str,
    leaf: &str,
) -> Result<Publisher<ipc::Service, P, ()>, TapError> {
    svc.publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .max_loaned_samples(2)
        .create()
        .map_err(|e| open_err(format!("iceoryx2 publisher on {}", name(instance, leaf)), e))
}

/// A subscriber on `leaf` with [`SUBSCRIBER_BUFFER`] samples of buffer.
pub fn subscriber<P: ZeroCopySend + Debug + Copy + 'static>(
    node: &Node<ipc::Service>,
    instance: &str,
    leaf: &str,
) -> Result<Subscriber<ipc::Service, P, ()>, TapError> {
    pubsub::<P>(node, instance, leaf)?
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| {
            open_err(
                format!("iceoryx2 subscriber on {}", name(instance, leaf)),
                e,
            )
        })
}

/// Publishes one value by copy; `false` if it could not be sent (the
/// caller counts it).
pub fn send<P: ZeroCopySend + Debug + Copy + 'static>(
    p: &Publisher<ipc::Service, P, ()>,
    v: P,
) -> bool {
    p.send_copy(v).is_ok()
}
