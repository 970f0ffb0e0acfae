//! Typed errors of radar-ipc. Every error names the service.

/// Everything that can go wrong publishing or receiving over shared memory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    /// The service name is not a valid iceoryx2 service name.
    #[error("invalid service name {service:?}: {reason}")]
    InvalidServiceName {
        /// The name given.
        service: String,
        /// Why iceoryx2 refused it.
        reason: String,
    },
    /// The iceoryx2 node could not be created (for example `/dev/shm` is not writable).
    #[error("cannot create an iceoryx2 node for {service:?} (is /dev/shm writable?): {reason}")]
    Node {
        /// The service the node was for.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// No publisher has created the service yet.
    #[error("no service {service:?} yet (is the publisher running?)")]
    NoService {
        /// The service name.
        service: String,
    },
    /// The service exists but could not be opened or created with these settings
    /// (another message type or version, incompatible history or buffer sizes, ...).
    #[error("cannot open service {service:?}: {reason}")]
    Service {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// The publisher or subscriber port could not be created (for example too many subscribers).
    #[error("cannot create a port on {service:?}: {reason}")]
    Port {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A message could not be sent.
    #[error("cannot publish on {service:?}: {reason}")]
    Send {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A message could not be received.
    #[error("cannot receive on {service:?}: {reason}")]
    Receive {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A message does not fit into its fixed-size shared-memory layout.
    #[error("message for {service:?} does not fit: {reason}")]
    TooLarge {
        /// The service name.
        service: String,
        /// What is too large and the limit.
        reason: String,
    },
    /// A scan to replay could not be read.
    #[error("{}: {reason}", path.display())]
    Read {
        /// The file or folder.
        path: std::path::PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Nobody subscribed within the time allowed.
    #[error("no subscriber connected within {waited:?}")]
    NoSubscriber {
        /// How long it waited.
        waited: std::time::Duration,
    },
    /// A received message holds a value outside its documented range.
    #[error("malformed message: {reason}")]
    Malformed {
        /// Which field and what it held.
        reason: String,
    },
}

/// Result with [`IpcError`].
pub type Result<T, E = IpcError> = std::result::Result<T, E>;
