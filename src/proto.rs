//! Generated protobuf message types (from `schemas/itzdem/*.proto`) and the descriptor set
//! that the recorder embeds as the MCAP schema data.

#[allow(clippy::all, missing_docs)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/itzdem.rs"));
}
pub use generated::*;

/// `google.protobuf.FileDescriptorSet` of every itzdem schema, imports included, no source info.
pub const DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/itzdem_descriptor.bin"));
