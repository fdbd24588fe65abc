//! ITZ strength distributions over the five contact layers (layer 1 touches the aggregate).
use serde::{Deserialize, Serialize};

/// Named ITZ distributions. Each gives five ratios that multiply the mortar bond modulus,
/// the linear modulus, the tensile strength and the cohesion (paper Table 2 rule).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ItzPreset {
    /// Paper Table 2: 0.80, 0.86, 0.90, 0.94, 0.98 (weakest at the aggregate).
    #[default]
    Table2,
    /// Linear from 0.80 at the aggregate to 0.98.
    Linear,
    /// Weakest in the middle layer, same mean as `table2`: 0.98, 0.86, 0.80, 0.86, 0.98.
    UShape,
    /// Every layer at the mean of `table2` (0.896): the "average" distribution.
    Uniform,
    /// ITZ contacts get mortar properties: the classic two-phase baseline.
    None,
    /// The five values of `itz.ratios`.
    Explicit,
}

/// Table 2 of the paper.
pub const TABLE2: [f64; 5] = [0.80, 0.86, 0.90, 0.94, 0.98];

impl ItzPreset {
    /// All presets that have fixed values (everything but `explicit`).
    pub const NAMED: [ItzPreset; 5] = [
        ItzPreset::Table2,
        ItzPreset::Linear,
        ItzPreset::UShape,
        ItzPreset::Uniform,
        ItzPreset::None,
    ];

    /// The five ratios; `explicit` takes them from `ratios` (validated beforehand).
    pub fn ratios(self, explicit: Option<&[f64]>) -> [f64; 5] {
        match self {
            ItzPreset::Table2 => TABLE2,
            ItzPreset::Linear => {
                let mut r = [0.0; 5];
                for (k, v) in r.iter_mut().enumerate() {
                    *v = 0.80 + 0.18 * k as f64 / 4.0;
                }
                r
            }
            ItzPreset::UShape => [0.98, 0.86, 0.80, 0.86, 0.98],
            ItzPreset::Uniform => [TABLE2.iter().sum::<f64>() / 5.0; 5],
            ItzPreset::None => [1.0; 5],
            ItzPreset::Explicit => {
                let mut r = [1.0; 5];
                if let Some(v) = explicit {
                    for (d, s) in r.iter_mut().zip(v) {
                        *d = *s;
                    }
                }
                r
            }
        }
    }

    /// The name used in pipeline files.
    pub fn name(self) -> &'static str {
        match self {
            ItzPreset::Table2 => "table2",
            ItzPreset::Linear => "linear",
            ItzPreset::UShape => "u-shape",
            ItzPreset::Uniform => "uniform",
            ItzPreset::None => "none",
            ItzPreset::Explicit => "explicit",
        }
    }
}
