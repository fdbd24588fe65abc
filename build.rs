//! Compiles `schemas/itzdem/*.proto` into Rust types (prost) and a FileDescriptorSet
//! (without source info) that the recorder embeds as the MCAP schema of every channel.
use prost::Message;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    let mut protos: Vec<PathBuf> = std::fs::read_dir("schemas/itzdem")?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "proto"))
        .collect();
    protos.sort();
    let rel: Vec<String> = protos
        .iter()
        .map(|p| format!("itzdem/{}", p.file_name().unwrap().to_string_lossy()))
        .collect();
    let fds = protox::compile(&rel, ["schemas"])?;
    let mut schema_fds = fds.clone();
    for f in &mut schema_fds.file {
        f.source_code_info = None;
    }
    std::fs::write(
        out_dir.join("itzdem_descriptor.bin"),
        schema_fds.encode_to_vec(),
    )?;
    prost_build::Config::new().compile_fds(fds)?;
    println!("cargo:rerun-if-changed=schemas/itzdem");
    Ok(())
}
