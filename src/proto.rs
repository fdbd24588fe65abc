//! Generated protobuf message types (from `schemas/itzdem/*.proto`, and the vendored official
//! Foxglove schemas in `schemas/foxglove/`) and the descriptor sets that the recorder embeds as
//! MCAP schema data.

#[allow(clippy::all, missing_docs)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/itzdem.rs"));
}
pub use generated::*;

/// The official `foxglove.*` visualisation schemas (`PointCloud`, `SceneUpdate`, ...).
#[allow(clippy::all, missing_docs)]
pub mod foxglove {
    include!(concat!(env!("OUT_DIR"), "/foxglove.rs"));
}

/// `google.protobuf.FileDescriptorSet` of every itzdem schema, imports included, no source info.
pub const DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/itzdem_descriptor.bin"));

/// `google.protobuf.FileDescriptorSet` of the vendored `foxglove.*` schemas, imports
/// (`google/protobuf/timestamp.proto`, `duration.proto`) included, no source info.
pub const FOXGLOVE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/foxglove_descriptor.bin"));
