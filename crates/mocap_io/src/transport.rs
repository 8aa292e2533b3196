//! Typed iceoryx2 publish-subscribe topics between processes.
//!
//! Each topic is a publish-subscribe service carrying its [`Message`] type plus
//! an event service of the same name: a publisher sends a sample and then
//! notifies, so a subscriber can sleep in a [`WaitSet`] (no busy polling) and a
//! deadline on the listener reports a silent publisher within one period.
//!
//! Every process opens a [`Bus`]: an iceoryx2 node under a configurable root
//! directory (tests use their own and run in parallel). Opening a bus first
//! removes the resources of dead nodes under that root, so a process killed
//! with SIGKILL can be restarted on the same service names (the stale-resource
//! trap of iceoryx2 issues #601 and #1584).

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetRunResult;
use messages::Message;
use std::path::{Path as StdPath, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Errors of the transport layer; each names the service or node involved.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A name iceoryx2 does not accept.
    #[error("invalid {what} `{name}`: {detail}")]
    InvalidName {
        /// "service", "node" or "root path".
        what: &'static str,
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// iceoryx2 refused an operation.
    #[error("{action} `{name}`: {detail}")]
    Iceoryx {
        /// What was attempted.
        action: &'static str,
        /// Service or node.
        name: String,
        /// iceoryx2's error.
        detail: String,
    },
}

fn ioerr(action: &'static str, name: &str, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Iceoryx {
        action,
        name: name.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Where and how processes meet.
#[derive(Debug, Clone, Default)]
pub struct BusSettings {
    /// iceoryx2 root directory (default: iceoryx2's own, `/tmp/iceoryx2`). All
    /// processes of one deployment must use the same.
    pub root: Option<PathBuf>,
    /// Samples a subscriber buffers before the publisher has to wait (default 2048:
    /// 5.7 s of 360 Hz mocap, so a briefly busy reader loses nothing).
    pub buffer: Option<usize>,
}

impl BusSettings {
    /// Settings with the root directory from `HITTER_IPC_ROOT` when set.
    pub fn from_env() -> Self {
        Self {
            root: std::env::var_os("HITTER_IPC_ROOT").map(PathBuf::from),
            buffer: None,
        }
    }

    fn buffer(&self) -> usize {
        self.buffer.unwrap_or(2048)
    }
}

/// One process' connection: an iceoryx2 node.
pub struct Bus {
    node: Node<ipc::Service>,
    settings: BusSettings,
    /// How many dead nodes' resources were removed when this bus opened.
    pub cleaned_dead_nodes: usize,
}

/// See [`iceoryx_config`].
const CREATION_TIMEOUT: Duration = Duration::from_secs(5);

fn iceoryx_config(settings: &BusSettings) -> Result<Config, TransportError> {
    // iceoryx2 warns on every start that it runs without a config file; only
    // errors are worth a line unless IOX2_LOG_LEVEL asks for more.
    set_log_level_from_env_or(LogLevel::Error);
    let mut config = Config::global_config().clone();
    // How long an open waits for another process still creating the same
    // service (1 s by default). Six processes starting at once on a loaded
    // 2-core machine took longer: `hitter run robot`'s planner failed with
    // `open topic hitter/heartbeat: HangsInCreation` (1 of 12 rehearsals).
    config.global.creation_timeout = CREATION_TIMEOUT;
    if let Some(root) = &settings.root {
        std::fs::create_dir_all(root)
            .map_err(|e| ioerr("create root directory", &root.display().to_string(), e))?;
        let text = root.display().to_string();
        let path = iceoryx2::prelude::Path::new(text.as_bytes()).map_err(|e| {
            TransportError::InvalidName {
                what: "root path",
                name: text.clone(),
                detail: format!("{e:?}"),
            }
        })?;
        config.global.set_root_path(&path);
    }
    Ok(config)
}

/// Removes the resources of every dead node under the settings' root; returns how many.
pub fn cleanup_dead_nodes(settings: &BusSettings) -> Result<usize, TransportError> {
    let config = iceoryx_config(settings)?;
    let mut cleaned = 0;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ioerr("list nodes", "all", e))?;
    Ok(cleaned)
}

fn service_name(topic: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(topic).map_err(|e| TransportError::InvalidName {
        what: "service",
        name: topic.to_string(),
        detail: format!("{e:?}"),
    })
}

impl Bus {
    /// Opens a node named `name` (e.g. `hitter-planner`), after removing dead nodes' resources.
    pub fn open(name: &str, settings: &BusSettings) -> Result<Self, TransportError> {
        let cleaned_dead_nodes = cleanup_dead_nodes(settings)?;
        let config = iceoryx_config(settings)?;
        let node_name = NodeName::new(name).map_err(|e| TransportError::InvalidName {
            what: "node",
            name: name.to_string(),
            detail: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .create::<ipc::Service>()
            .map_err(|e| ioerr("create node", name, e))?;
        Ok(Self {
            node,
            settings: settings.clone(),
            cleaned_dead_nodes,
        })
    }

    fn pubsub<T: Message>(&self) -> Result<PubSubFactory<ipc::Service, T, ()>, TransportError> {
        self.node
            .service_builder(&service_name(T::TOPIC)?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(self.settings.buffer())
            .history_size(0)
            .max_publishers(4)
            .max_subscribers(16)
            .max_nodes(32)
            .enable_safe_overflow(false)
            .open_or_create()
            .map_err(|e| ioerr("open topic", T::TOPIC, e))
    }

    fn event(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, TransportError>
    {
        self.node
            .service_builder(&service_name(topic)?)
            .event()
            .max_notifiers(4)
            .max_listeners(16)
            .max_nodes(32)
            .open_or_create()
            .map_err(|e| ioerr("open event", topic, e))
    }

    /// A publisher on `T`'s topic. When a subscriber's buffer is full it waits
    /// (nothing is dropped silently).
    pub fn publisher<T: Message>(&self) -> Result<Publisher<T>, TransportError> {
        let service = self.pubsub::<T>()?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| ioerr("create publisher", T::TOPIC, e))?;
        let notifier = self
            .event(T::TOPIC)?
            .notifier_builder()
            .create()
            .map_err(|e| ioerr("create notifier", T::TOPIC, e))?;
        Ok(Publisher {
            service,
            publisher,
            notifier,
        })
    }

    /// A subscriber on `T`'s topic with its wake-up listener.
    pub fn subscriber<T: Message>(&self) -> Result<Subscriber<T>, TransportError> {
        let service = self.pubsub::<T>()?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| ioerr("create subscriber", T::TOPIC, e))?;
        let listener = self
            .event(T::TOPIC)?
            .listener_builder()
            .create()
            .map_err(|e| ioerr("create listener", T::TOPIC, e))?;
        Ok(Subscriber {
            service,
            subscriber,
            listener,
        })
    }

    /// Sleeps up to `timeout`; false once SIGINT or SIGTERM arrived (and on
    /// every call after that).
    pub fn wait(&self, timeout: Duration) -> bool {
        if termination_requested() {
            return false;
        }
        // The node's wait fails only on SIGINT or SIGTERM, which it consumes.
        let woke = self.node.wait(timeout).is_ok();
        !latch_termination(!woke)
    }

    /// The root directory in use (None: iceoryx2's default).
    pub fn root(&self) -> Option<&StdPath> {
        self.settings.root.as_deref()
    }
}

/// Sends `T` on its topic and wakes the subscribers.
pub struct Publisher<T: Message> {
    service: PubSubFactory<ipc::Service, T, ()>,
    publisher: IoxPublisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Message> Publisher<T> {
    /// Publishes one message (copied once into shared memory) and notifies.
    pub fn publish(&self, message: &T) -> Result<(), TransportError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| ioerr("loan sample", T::TOPIC, e))?;
        let sample = sample.write_payload(*message);
        sample.send().map_err(|e| ioerr("send", T::TOPIC, e))?;
        self.notifier
            .notify()
            .map_err(|e| ioerr("notify", T::TOPIC, e))?;
        Ok(())
    }

    /// Subscribers currently connected to the topic.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// Receives `T` from its topic.
pub struct Subscriber<T: Message> {
    service: PubSubFactory<ipc::Service, T, ()>,
    subscriber: IoxSubscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

impl<T: Message> Subscriber<T> {
    /// The next message, if one is waiting.
    pub fn receive(&self) -> Result<Option<T>, TransportError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| ioerr("receive", T::TOPIC, e))?;
        Ok(sample.map(|s| *s))
    }

    /// The next message, sleeping up to `timeout` for one to arrive.
    pub fn receive_within(&self, timeout: Duration) -> Result<Option<T>, TransportError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            // Consume wake-ups first: one that comes after this is for data
            // the next `receive` sees or a later wait wakes up for.
            self.clear_wakeups();
            if let Some(m) = self.receive()? {
                return Ok(Some(m));
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            self.listener
                .timed_wait(|_| {}, deadline - now)
                .map_err(|e| ioerr("wait", T::TOPIC, e))?;
        }
    }

    /// The next message, spinning on the queue up to `timeout` (lowest
    /// latency; keeps a core busy).
    pub fn poll_within(&self, timeout: Duration) -> Result<Option<T>, TransportError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(m) = self.receive()? {
                return Ok(Some(m));
            }
            if std::time::Instant::now() >= deadline {
                return Ok(None);
            }
            std::hint::spin_loop();
        }
    }

    /// Clears pending wake-ups. Call it before draining with
    /// [`Subscriber::receive`], never after (a wake-up for data that arrived
    /// after the last `receive` would be lost).
    pub fn clear_wakeups(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// True when a message is waiting (does not take it).
    pub fn has_data(&self) -> Result<bool, TransportError> {
        self.subscriber
            .has_samples()
            .map_err(|e| ioerr("check for samples", T::TOPIC, e))
    }

    /// Publishers currently connected to the topic.
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// The listener to attach to a [`WaitSet`].
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// What woke a [`Waiter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Data may be waiting on the subscriber with this index.
    Data(usize),
    /// The subscriber with this index heard nothing within its deadline.
    Silent(usize),
    /// The timeout passed.
    Timeout,
    /// SIGINT or SIGTERM: stop.
    Stop,
}

/// Whether [`event_loop`] goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep waiting.
    Continue,
    /// Leave the loop.
    Stop,
}

/// Sleeps on `listeners` (each with an optional deadline) and calls `on` for
/// every wake-up: data, a missed deadline, a `tick` with nothing, or a stop
/// signal (SIGINT/SIGTERM, after which the loop ends). The listeners are
/// attached to one iceoryx2 [`WaitSet`] for the whole loop.
pub fn event_loop(
    listeners: &[(&Listener<ipc::Service>, Option<Duration>)],
    tick: Duration,
    mut on: impl FnMut(Wake) -> Flow,
) -> Result<(), TransportError> {
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| ioerr("create waitset", "-", e))?;
    let mut guards = Vec::with_capacity(listeners.len());
    for (listener, deadline) in listeners {
        let guard = match deadline {
            Some(d) => waitset.attach_deadline(*listener, *d),
            None => waitset.attach_notification(*listener),
        }
        .map_err(|e| ioerr("attach listener", "waitset", e))?;
        guards.push(guard);
    }
    loop {
        if termination_requested() {
            on(Wake::Stop);
            return Ok(());
        }
        let mut flow = Flow::Continue;
        let mut woke = false;
        let result = waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, g) in guards.iter().enumerate() {
                        let wake = if id.has_event_from(g) {
                            Wake::Data(i)
                        } else if id.has_missed_deadline(g) {
                            Wake::Silent(i)
                        } else {
                            continue;
                        };
                        woke = true;
                        if on(wake) == Flow::Stop {
                            flow = Flow::Stop;
                            return CallbackProgression::Stop;
                        }
                    }
                    CallbackProgression::Continue
                },
                tick,
            )
            .map_err(|e| ioerr("wait", "waitset", e))?;
        if matches!(
            result,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            latch_termination(true);
            on(Wake::Stop);
            return Ok(());
        }
        if flow == Flow::Continue && !woke {
            flow = on(Wake::Timeout);
        }
        if flow == Flow::Stop {
            return Ok(());
        }
    }
}

/// Set once a SIGINT or SIGTERM was seen. iceoryx2 keeps only the last
/// signal and clears it when anything reads it (its node's and waitset's
/// waits, our checks), so without this latch the first reader would hide a
/// signal from every other one, and a process stopped during start-up could
/// miss its stop.
static TERMINATION: AtomicBool = AtomicBool::new(false);

/// Latches a termination `seen` by one of the readers; true once latched.
fn latch_termination(seen: bool) -> bool {
    if seen {
        TERMINATION.store(true, Ordering::SeqCst);
    }
    TERMINATION.load(Ordering::SeqCst)
}

/// A SIGINT or SIGTERM arrived (after [`catch_termination_signals`]), for
/// loops that do not wait on the bus. Once true, true for good.
pub fn termination_requested() -> bool {
    latch_termination(iceoryx2_bb_posix::signal::SignalHandler::termination_requested())
}

/// Installs the handler through which iceoryx2 sees SIGINT and SIGTERM
/// ([`Bus::wait`] then returns false), now rather than when the first node is
/// created: a role signalled while it was still reading its input died with
/// the default action, and a recorder left its log missing or without its end.
/// Call it first thing in a process that runs a role.
pub fn catch_termination_signals() {
    // The first use installs the handler; a signal already there is latched.
    termination_requested();
}
