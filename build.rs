//! Compiles `schemas/itzdem/*.proto` and the vendored `schemas/foxglove/*.proto` into Rust types
//! (prost) and one FileDescriptorSet per package (imports included, no source info) that the
//! recorder embeds as the MCAP schema data of every channel.
use prost::Message;
use std::path::{Path, PathBuf};

/// Compiles every `.proto` in `schemas/<package>` and writes `<package>_descriptor.bin`.
fn compile_package(package: &str, out_dir: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let mut protos: Vec<PathBuf> = std::fs::read_dir(format!("schemas/{package}"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "proto"))
        .collect();
    protos.sort();
    let rel: Vec<String> = protos
        .iter()
        .map(|p| format!("{package}/{}", p.file_name().unwrap().to_string_lossy()))
        .collect();
    let fds = protox::compile(&rel, ["schemas"])?;
    let mut schema_fds = fds.clone();
    for f in &mut schema_fds.file {
        f.source_code_info = None;
    }
    std::fs::write(
        out_dir.join(format!("{package}_descriptor.bin")),
        schema_fds.encode_to_vec(),
    )?;
    prost_build::Config::new().compile_fds(fds)?;
    println!("cargo:rerun-if-changed=schemas/{package}");
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    compile_package("itzdem", &out_dir)?;
    compile_package("foxglove", &out_dir)?;
    Ok(())
}
