//! Creating iceoryx2 nodes quietly, and checking service names.

use std::sync::Once;

use iceoryx2::prelude::*;

use crate::error::{IpcError, Result};

/// The iceoryx2 service flavour used everywhere: inter-process, with ports that are `Send`
/// and `Sync` so a publisher can live in any thread of the pipeline. It shares the same
/// shared-memory layout as `ipc::Service`, so other iceoryx2 programs (Python, C++) interoperate.
pub(crate) type Flavour = ipc_threadsafe::Service;

static QUIET: Once = Once::new();

/// Loads iceoryx2's global configuration once per process without its "No config file was
/// loaded" warning (a config file, when present, is still used), then sets the log level
/// from `IOX2_LOG_LEVEL`, defaulting to warnings only.
fn init_quietly() {
    QUIET.call_once(|| {
        set_log_level(LogLevel::Error);
        let _ = Config::global_config();
        set_log_level_from_env_or(LogLevel::Warn);
    });
}

/// A parsed service name.
pub(crate) fn service_name(service: &str) -> Result<ServiceName> {
    ServiceName::new(service).map_err(|e| IpcError::InvalidServiceName {
        service: service.to_string(),
        reason: format!("{e:?}"),
    })
}

/// A new node for `service`.
pub(crate) fn create_node(service: &str) -> Result<Node<Flavour>> {
    init_quietly();
    NodeBuilder::new()
        // Signals are the application's business, not a reason to fail a wait.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Flavour>()
        .map_err(|e| IpcError::Node {
            service: service.to_string(),
            reason: format!("{e:?}"),
        })
}

/// A service name no other process or earlier run uses: `<prefix>/<process id>/<ns since
/// the epoch>` (for tests and examples that must not meet each other's services).
pub fn unique_service_name(prefix: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{prefix}/{}/{nanos}", std::process::id())
}
