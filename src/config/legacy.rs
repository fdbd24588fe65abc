//! Pipelines of the earlier layout, whose one `[loading]` table held both what is done to the
//! specimen (now `[experiment]`) and how it is integrated (now `[solver]`).
//!
//! A pipeline file of that layout, and a `--set` or sweep key under `loading.`, is refused
//! with the new name of every old key it has ([`refuse`], [`moved_key`]). The pipeline text
//! stored inside archived logs, specimen files and run folders is migrated instead
//! ([`migrate`]), so those stay readable; a removed approximation is accepted there only when
//! it was off.
use crate::error::{Error, Result};

/// Where a key of the old `[loading]` table went.
#[derive(Clone, Copy)]
enum Move {
    /// Renamed to this dotted key, value unchanged.
    To(&'static str),
    /// `selective_mass_substeps`: 0 and 1 became the switch `solver.selective_mass_scaling`,
    /// more substeps are gone.
    Selective,
    /// The approximation is gone; its off value (`false` or 0) is accepted in stored text.
    Removed,
}

/// The old `[loading]` keys, in the order of the old table.
const MOVES: &[(&str, Move)] = &[
    (
        "platen_velocity_m_s",
        Move::To("experiment.platen_velocity_m_s"),
    ),
    ("ramp_steps", Move::To("experiment.ramp_steps")),
    ("settle_steps", Move::To("experiment.settle_steps")),
    ("platen_friction", Move::To("experiment.platen_friction")),
    ("platen_cap_mm", Move::To("experiment.platen_cap_mm")),
    ("damping", Move::To("solver.damping")),
    ("timestep_safety", Move::To("solver.timestep_safety")),
    ("density_scaling", Move::To("solver.density_scaling")),
    (
        "aggregate_mass_scaling",
        Move::To("solver.aggregate_mass_scaling"),
    ),
    ("rigid_aggregates", Move::To("solver.rigid_aggregates")),
    ("affine_aggregates", Move::Removed),
    ("subcycle_aggregates", Move::Removed),
    ("aggregate_shell_layers", Move::Removed),
    ("selective_mass_substeps", Move::Selective),
    ("adaptive", Move::To("solver.adaptive_rate")),
    (
        "stop_post_peak_fraction",
        Move::To("experiment.stop_post_peak_fraction"),
    ),
    ("max_strain", Move::To("experiment.max_strain")),
];

/// What a message says of a removed approximation.
pub const REMOVED: &str = "removed: see docs/approximations.md";

/// The removed particle numbering.
const AGGREGATES_FIRST: &str = "aggregates-first";

fn move_of(key: &str) -> Option<Move> {
    MOVES.iter().find(|(k, _)| *k == key).map(|&(_, m)| m)
}

/// What became of the old dotted key `key` (`loading.x`, `loading.adaptive.y`), as a phrase
/// for a message; `None` for a key that is not of the old layout.
pub fn moved_key(key: &str) -> Option<String> {
    let rest = key.strip_prefix("loading")?;
    if rest.is_empty() {
        return Some("the [loading] table is now [experiment] and [solver]".into());
    }
    let rest = rest.strip_prefix('.')?;
    let (head, tail) = rest.split_once('.').unwrap_or((rest, ""));
    Some(match move_of(head) {
        Some(Move::To(new)) if tail.is_empty() => format!("now `{new}`"),
        Some(Move::To(new)) => format!("now `{new}.{tail}`"),
        Some(Move::Selective) => format!(
            "now `solver.selective_mass_scaling` (true for 1, false for 0; more substeps {REMOVED})"
        ),
        Some(Move::Removed) => REMOVED.to_string(),
        None => "the [loading] table is now [experiment] and [solver]".into(),
    })
}

/// Refuses a pipeline of the old layout (a `[loading]` table, or the removed particle order),
/// before any key is deserialised, with one message naming each old key and its new one.
pub fn refuse(table: &toml::Table, source: &str) -> Result<()> {
    let mut moves = Vec::new();
    if let Some(loading) = table.get("loading") {
        match loading.as_table() {
            Some(t) => {
                for key in t.keys() {
                    let old = format!("loading.{key}");
                    let new = moved_key(&old).unwrap_or_default();
                    moves.push(format!("`{old}`: {new}"));
                }
            }
            None => moves.push("`loading`: now the tables [experiment] and [solver]".into()),
        }
    }
    if aggregates_first(table) {
        moves.push(format!(
            "`particles.order` = \"{AGGREGATES_FIRST}\": {REMOVED}"
        ));
    }
    if moves.is_empty() {
        return Ok(());
    }
    Err(Error::ConfigParse {
        file: source.to_string(),
        message: format!(
            "a pipeline of the old layout: [loading] is now [experiment] (what is done to the \
             specimen) and [solver] (how it is integrated); move {}",
            moves.join("; ")
        ),
    })
}

fn aggregates_first(table: &toml::Table) -> bool {
    table
        .get("particles")
        .and_then(|p| p.get("order"))
        .and_then(|o| o.as_str())
        == Some(AGGREGATES_FIRST)
}

/// Whether `v` is a removed approximation's off value.
fn is_off(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Boolean(false) | toml::Value::Integer(0))
}

/// The stored pipeline `table` in today's layout: every old `[loading]` key moved to its new
/// place (a key already at the new place wins), a removed approximation dropped when it was
/// off; Err when it was on (the run used a model this version no longer has).
pub fn migrate(table: &mut toml::Table, source: &str) -> Result<()> {
    let refused = |key: &str, v: &toml::Value| Error::Config {
        file: source.to_string(),
        key: format!("loading.{key}"),
        got: v.to_string(),
        allowed: format!("only its off value can be read any more ({REMOVED})"),
    };
    if aggregates_first(table) {
        return Err(Error::Config {
            file: source.to_string(),
            key: "particles.order".into(),
            got: format!("\"{AGGREGATES_FIRST}\""),
            allowed: REMOVED.into(),
        });
    }
    let Some(loading) = table.remove("loading") else {
        return Ok(());
    };
    let Some(loading) = loading.as_table().cloned() else {
        return Err(Error::ConfigParse {
            file: source.to_string(),
            message: "`loading` is not a table".into(),
        });
    };
    for (key, v) in loading {
        let (new, v) = match move_of(&key) {
            Some(Move::To(new)) => (new, v),
            Some(Move::Selective) => match v.as_integer() {
                Some(0) => ("solver.selective_mass_scaling", toml::Value::Boolean(false)),
                Some(1) => ("solver.selective_mass_scaling", toml::Value::Boolean(true)),
                _ => return Err(refused(&key, &v)),
            },
            Some(Move::Removed) if is_off(&v) => continue,
            Some(Move::Removed) => return Err(refused(&key, &v)),
            // An unknown old key: left where it was, so that the usual message names it.
            None => {
                let back = table
                    .entry("loading")
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                if let Some(t) = back.as_table_mut() {
                    t.insert(key, v);
                }
                continue;
            }
        };
        let (section, field) = new.split_once('.').unwrap_or((new, ""));
        let t = table
            .entry(section)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let Some(t) = t.as_table_mut() {
            t.entry(field).or_insert(v);
        }
    }
    Ok(())
}
