//! pipelines/brazilian-small.toml shrunk to a 30 mm disc with tiny.toml's disks and aggregates,
//! for the Brazilian and calibration tests.

/// The pipeline text of the tiny disc.
pub fn tiny_disc_text() -> String {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/brazilian-small.toml");
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("diameter_mm = 75.0", "diameter_mm = 30.0")
        .replace("width_mm = 75.0", "width_mm = 30.0")
        .replace("height_mm = 75.0", "height_mm = 30.0")
        .replace("radius_min_mm = 0.40", "radius_min_mm = 0.50")
        .replace("radius_max_mm = 0.50", "radius_max_mm = 0.60")
        .replace("area_fraction = 0.40", "area_fraction = 0.30")
        .replace(
            "class_radius_mm = [[10.0, 15.0], [7.5, 10.0], [2.5, 7.5]]",
            "class_radius_mm = [[4.0, 6.0], [3.0, 4.0], [1.5, 3.0]]",
        )
        .replace("bearing_strip_mm = 12.0", "bearing_strip_mm = 5.0")
        .replace(
            "platen_velocity_m_s = 0.006666666666666667",
            "platen_velocity_m_s = 0.02",
        );
    assert!(text.contains("diameter_mm = 30.0") && text.contains("= 0.02"));
    text
}
