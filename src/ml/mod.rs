//! Learning code. Synchronous and free of tokio and axum: callers in the service run it on
//! the blocking pool or a dedicated thread.

pub mod encoder;
pub(crate) mod fastmath;
pub mod graph;
pub mod plot;
pub mod rgcn;
pub mod run;
pub mod run_folder;
pub mod selection;

use burn::tensor::Device;

/// The device every model in cpmem runs on: burn's pure-Rust CPU backend (flex).
///
/// One place to change should a GPU backend ever be wanted.
pub fn cpu_device() -> Device {
    Device::flex()
}
