//! Dotted-key overrides of a pipeline: `--set key=value` on the command line and the axes and
//! modes of a sweep file go through the same two functions, so both name keys the same way.
use super::{LoadedPipeline, Pipeline};
use crate::error::{Error, Result};

/// Set `a.b.c` in a TOML table, creating missing tables; Err(allowed) if a prefix is a value.
pub(crate) fn set_dotted(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), String> {
    if let Some(moved) = super::legacy::moved_key(key) {
        return Err(moved);
    }
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or(key);
    if last.is_empty() || parts.iter().any(|p| p.is_empty()) {
        return Err("a dotted key such as `experiment.platen_velocity_m_s`".into());
    }
    let mut t = table;
    for (i, p) in parts.iter().enumerate() {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(inner) => inner,
            _ => {
                return Err(format!(
                    "`{}` is a value, not a table, in the base pipeline",
                    parts[..=i].join(".")
                ));
            }
        };
    }
    if matches!(t.get(last), Some(toml::Value::Table(_))) {
        return Err(format!(
            "`{key}` is a table in the base pipeline; name one of its keys"
        ));
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Canonical text of a value: strings bare, floats in Rust's shortest round-trip form.
pub fn display_value(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(f) => format!("{f:?}"),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::Datetime(d) => d.to_string(),
        toml::Value::Array(a) => format!(
            "[{}]",
            a.iter().map(display_value).collect::<Vec<_>>().join(",")
        ),
        toml::Value::Table(t) => format!(
            "{{{}}}",
            t.iter()
                .map(|(k, v)| format!("{k}={}", display_value(v)))
                .collect::<Vec<_>>()
                .join(",")
        ),
    }
}

/// A command-line value as TOML: a number, boolean, array or quoted string as written; any
/// other text as a bare string (so `itz.preset=linear` needs no shell quoting).
fn parse_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// `... TOML parse error at line 26, column 1: unknown field ...` without the position.
fn without_position(message: &str) -> String {
    const AT: &str = "TOML parse error at line ";
    match message.find(AT) {
        Some(i) => match message[i..].find(": ") {
            Some(j) => format!("{}{}", &message[..i], &message[i + j + 2..]),
            None => message.to_string(),
        },
        None => message.to_string(),
    }
}

impl LoadedPipeline {
    /// The pipeline with `key=value` overrides (`--set`) applied in order and validated again.
    /// The stored text (logs, specimen files) is the merged pipeline, headed by the overrides
    /// as comments, so a log names what actually ran.
    pub fn with_overrides(self, sets: &[String]) -> Result<LoadedPipeline> {
        if sets.is_empty() {
            return Ok(self);
        }
        let mut table: toml::Table =
            toml::from_str(&self.text).map_err(|e| Error::ConfigParse {
                file: self.source.clone(),
                message: super::one_line(&e.to_string()),
            })?;
        let bad = |key: &str, got: &str, allowed: String| Error::Config {
            file: "--set".into(),
            key: key.to_string(),
            got: got.to_string(),
            allowed,
        };
        let mut head = format!("# {} with overrides:\n", self.source);
        for s in sets {
            let Some((key, text)) = s.split_once('=') else {
                return Err(bad(s, "(no value)", "KEY=VALUE".into()));
            };
            let (key, text) = (key.trim(), text.trim());
            let value = parse_value(text);
            head.push_str(&format!("# {key} = {}\n", display_value(&value)));
            set_dotted(&mut table, key, value).map_err(|allowed| bad(key, text, allowed))?;
        }
        let body = toml::to_string(&table).map_err(|e| Error::Other(format!("--set: {e}")))?;
        let source = format!("{} with --set", self.source);
        let pipeline = Pipeline::from_toml(&body, &source).map_err(|e| match e {
            // A line number would point into the merged text, which the user never sees.
            Error::ConfigParse { file, message } => Error::ConfigParse {
                file,
                message: without_position(&message),
            },
            other => other,
        })?;
        Ok(LoadedPipeline {
            pipeline,
            source,
            text: format!("{head}\n{body}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> LoadedPipeline {
        LoadedPipeline::load(None).unwrap()
    }

    #[test]
    fn overrides_set_typed_values_and_read_back() {
        let lp = small()
            .with_overrides(&[
                "experiment.platen_velocity_m_s = 0.01".into(),
                "itz.preset=linear".into(),
                "seed=7".into(),
                "recording.viz=false".into(),
            ])
            .unwrap();
        assert_eq!(lp.pipeline.experiment.platen_velocity_m_s, 0.01);
        assert_eq!(lp.pipeline.itz.preset, super::super::ItzPreset::Linear);
        assert_eq!(lp.pipeline.seed, 7);
        assert!(!lp.pipeline.recording.viz);
        // The stored text is the pipeline that ran: it parses back to the same values.
        let back = LoadedPipeline::from_text(&lp.text, "back").unwrap();
        assert_eq!(back.pipeline, lp.pipeline);
        assert!(lp.text.starts_with("# <embedded"));
        // Everything not named is left as it was.
        let mut expect = small().pipeline;
        expect.experiment.platen_velocity_m_s = 0.01;
        expect.itz.preset = super::super::ItzPreset::Linear;
        expect.seed = 7;
        expect.recording.viz = false;
        assert_eq!(lp.pipeline, expect);
    }

    #[test]
    fn no_overrides_keep_the_text() {
        let lp = small();
        let text = lp.text.clone();
        assert_eq!(lp.with_overrides(&[]).unwrap().text, text);
    }

    #[test]
    fn bad_overrides_name_the_key_and_value() {
        let msg = |s: &str| small().with_overrides(&[s.into()]).unwrap_err().to_string();
        assert!(msg("experiment.platen_velocity").contains("`experiment.platen_velocity`"));
        let unknown = msg("experiment.platen_speed=1");
        assert!(unknown.contains("platen_speed"), "{unknown}");
        assert!(
            !unknown.contains("line "),
            "no position in the unseen merged text: {unknown}"
        );
        let range = msg("solver.damping=1.5");
        assert!(
            range.contains("solver.damping") && range.contains("1.5"),
            "{range}"
        );
        let table = msg("experiment=1");
        assert!(table.contains("is a table"), "{table}");
        let typed = msg("solver.damping=fast");
        assert!(typed.contains("damping"), "{typed}");
        assert!(msg("=3").contains("dotted key"));
    }
}
