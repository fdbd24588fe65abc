//! Analysis settings: how a recorded run is cut into stages and states and how displacement
//! patterns around cracks are measured. Loaded from a TOML file with one `[analysis]` table
//! (sub-tables `[analysis.modulus]`, `[analysis.stages]`, ...); every key is optional and
//! unknown keys are rejected. Lengths are in multiples of the mean particle diameter D
//! (computed from the specimen), so one file fits every specimen size.
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Name used in messages for the built-in defaults.
pub const DEFAULT_NAME: &str = "<default analysis settings>";

/// Every analysis setting. `AnalysisConfig::default()` is what `analyze` uses without `--config`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnalysisConfig {
    #[serde(default)]
    pub modulus: ModulusConfig,
    #[serde(default)]
    pub stages: StageConfig,
    #[serde(default)]
    pub states: StateConfig,
    #[serde(default)]
    pub zones: ZoneConfig,
    #[serde(default)]
    pub clustering: ClusterConfig,
    #[serde(default)]
    pub patterns: PatternConfig,
}

/// Young's modulus and Poisson's ratio: secant between two stress levels on the pre-peak branch.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModulusConfig {
    /// Lower stress level as a fraction of peak. Default 0.30 (above the seating/ramp start).
    #[serde(default = "d_mod_lo")]
    pub lower_fraction: f64,
    /// Upper stress level as a fraction of peak. Default 0.50 (below crack-induced softening).
    #[serde(default = "d_mod_hi")]
    pub upper_fraction: f64,
}

/// Stage bounds (paper 4.1): I to `stage1_end`, II to `stage2_end`, III to the peak,
/// IV from the peak down to `post_peak_end` on the softening branch, V the rest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    /// End of stage I, fraction of peak on the pre-peak branch. Default 0.50.
    #[serde(default = "d_s1")]
    pub stage1_end: f64,
    /// End of stage II, fraction of peak on the pre-peak branch. Default 0.80.
    #[serde(default = "d_s2")]
    pub stage2_end: f64,
    /// End of stage IV, fraction of peak on the post-peak branch. Default 0.60.
    #[serde(default = "d_s4")]
    pub post_peak_end: f64,
    /// The maximum counts as the peak only if a later sample falls to (1 - this) x maximum;
    /// otherwise the curve is reported as cut short before the peak. Default 0.02.
    #[serde(default = "d_confirm")]
    pub peak_confirm_drop: f64,
}

/// States A-E (paper Fig. 5): A at `pre_peak` x peak before the peak, B at the peak,
/// C, D, E at `post_peak[0..3]` x peak after it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StateConfig {
    /// State A, fraction of peak on the pre-peak branch. Default 0.90.
    #[serde(default = "d_pre")]
    pub pre_peak: f64,
    /// States C, D, E, fractions of peak on the post-peak branch, decreasing. Default [0.9, 0.7, 0.5].
    #[serde(default = "d_post")]
    pub post_peak: [f64; 3],
}

/// Where a crack is: near the platens, in the centre, or elsewhere. Zones are measured on the
/// specimen's initial bounding box (W x H).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ZoneConfig {
    /// A crack within this fraction of H from the top or bottom edge is "near the platens".
    /// Default 0.15 (the end zones where platen friction/confinement dominates; 45 mm of 300).
    #[serde(default = "d_platen")]
    pub platen_band_fraction: f64,
    /// The centre zone is the central rectangle spanning this fraction of W and of H.
    /// Default 0.50 (the middle half in each direction, a quarter of the area).
    #[serde(default = "d_centre")]
    pub centre_fraction: f64,
}

/// Linking single cracks into macro-cracks (physics.md 9.3 step 1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ClusterConfig {
    /// Two cracks are adjacent when their centres are within this many D. Default 3.
    #[serde(default = "d_cl_dist")]
    pub distance_diameters: f64,
    /// ... and their crack lines differ by less than this angle (deg). Default 30.
    #[serde(default = "d_cl_angle")]
    pub angle_deg: f64,
}

/// Which displacement increment the patterns use.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DisplacementWindow {
    /// Total displacement since the start of loading (what the paper's arrows show).
    SinceStart,
    /// Displacement between the previous state's frame and this state's (A: since start).
    SincePreviousState,
    /// Displacement over the last `n` recorded particle frames before the state's frame.
    LastFrames(u32),
}

/// Displacement patterns around cracks (paper 4.2, physics.md 9.3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PatternConfig {
    /// Particles up to this many D from the crack line on each side form that side. Default 3.
    #[serde(default = "d_radius")]
    pub radius_diameters: f64,
    /// Length of the crack-line window along the crack (D). Default 8 (physics.md: 5-10 D).
    #[serde(default = "d_seg")]
    pub segment_length_diameters: f64,
    /// Displacement window. Default `since_start`: the paper's figures show total
    /// displacements, so raw angles stay comparable with Figs. 7-8, and only one frame per state
    /// is read. The history and the homogeneous compression that dominate total displacements
    /// are removed in the affine-corrected angle and in the crack-line jump reported alongside.
    /// TOML: `window = "since_start"`, `"since_previous_state"` or `{ last_frames = 5 }`.
    #[serde(default = "d_window")]
    pub window: DisplacementWindow,
    /// Divergence-angle thresholds (deg): below `[0]` tensile compliant, below `[1]` tensile
    /// opposite, below `[2]` mixed tensile-shear, else opposite. Default `[20, 70, 120]`
    /// (physics.md 9.3).
    #[serde(default = "d_thresholds")]
    pub angle_thresholds_deg: [f64; 3],
    /// Opposite vectors (angle >= `thresholds[2]`) are shear opposite when the mode angle
    /// psi = atan2(|sliding|, opening) of the crack-line jump is at least this (deg), otherwise
    /// opposed opening, counted as tensile opposite. Default 45 (sliding exceeds opening).
    #[serde(default = "d_split")]
    pub opening_sliding_split_deg: f64,
    /// Fewer particles than this on either side leaves the crack unclassified. Default 3.
    #[serde(default = "d_min_side")]
    pub min_side_particles: u32,
    /// A crack-line jump smaller than this many D means no relative motion (rigid or
    /// homogeneous field): unclassified. Default 1e-4 (0.045 um at D = 0.45 mm; a bond opens
    /// about 0.2 um when it breaks in tension).
    #[serde(default = "d_min_jump")]
    pub min_jump_diameters: f64,
    /// Clusters per state drawn with arrows in patterns_*.png and listed in the report. Default 8.
    #[serde(default = "d_repr")]
    pub representative_per_state: u32,
    /// Also classify every single crack (not only clusters). Default true.
    #[serde(default = "d_true")]
    pub per_crack: bool,
}

fn d_mod_lo() -> f64 {
    0.30
}
fn d_mod_hi() -> f64 {
    0.50
}
fn d_s1() -> f64 {
    0.50
}
fn d_s2() -> f64 {
    0.80
}
fn d_s4() -> f64 {
    0.60
}
fn d_confirm() -> f64 {
    0.02
}
fn d_pre() -> f64 {
    0.90
}
fn d_post() -> [f64; 3] {
    [0.9, 0.7, 0.5]
}
fn d_platen() -> f64 {
    0.15
}
fn d_centre() -> f64 {
    0.50
}
fn d_cl_dist() -> f64 {
    3.0
}
fn d_cl_angle() -> f64 {
    30.0
}
fn d_radius() -> f64 {
    3.0
}
fn d_seg() -> f64 {
    8.0
}
fn d_window() -> DisplacementWindow {
    DisplacementWindow::SinceStart
}
fn d_thresholds() -> [f64; 3] {
    [20.0, 70.0, 120.0]
}
fn d_split() -> f64 {
    45.0
}
fn d_min_side() -> u32 {
    3
}
fn d_min_jump() -> f64 {
    1e-4
}
fn d_repr() -> u32 {
    8
}
fn d_true() -> bool {
    true
}

impl Default for ModulusConfig {
    fn default() -> Self {
        ModulusConfig {
            lower_fraction: d_mod_lo(),
            upper_fraction: d_mod_hi(),
        }
    }
}
impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            stage1_end: d_s1(),
            stage2_end: d_s2(),
            post_peak_end: d_s4(),
            peak_confirm_drop: d_confirm(),
        }
    }
}
impl Default for StateConfig {
    fn default() -> Self {
        StateConfig {
            pre_peak: d_pre(),
            post_peak: d_post(),
        }
    }
}
impl Default for ZoneConfig {
    fn default() -> Self {
        ZoneConfig {
            platen_band_fraction: d_platen(),
            centre_fraction: d_centre(),
        }
    }
}
impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig {
            distance_diameters: d_cl_dist(),
            angle_deg: d_cl_angle(),
        }
    }
}
impl Default for PatternConfig {
    fn default() -> Self {
        PatternConfig {
            radius_diameters: d_radius(),
            segment_length_diameters: d_seg(),
            window: d_window(),
            angle_thresholds_deg: d_thresholds(),
            opening_sliding_split_deg: d_split(),
            min_side_particles: d_min_side(),
            min_jump_diameters: d_min_jump(),
            representative_per_state: d_repr(),
            per_crack: d_true(),
        }
    }
}

/// The file shape: one `[analysis]` table.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnalysisFile {
    #[serde(default)]
    analysis: AnalysisConfig,
}

impl AnalysisConfig {
    /// Load and validate `path`, or the defaults when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<AnalysisConfig> {
        match path {
            None => {
                let c = AnalysisConfig::default();
                c.validate(DEFAULT_NAME)?;
                Ok(c)
            }
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
                Self::from_toml(&text, &p.display().to_string())
            }
        }
    }

    /// Parse and validate TOML text; `source` names it in messages.
    pub fn from_toml(text: &str, source: &str) -> Result<AnalysisConfig> {
        let f: AnalysisFile = toml::from_str(text).map_err(|e| Error::ConfigParse {
            file: source.to_string(),
            message: e.to_string().lines().collect::<Vec<_>>().join(" "),
        })?;
        f.analysis.validate(source)?;
        Ok(f.analysis)
    }

    /// Range and ordering checks; each failure names the key.
    pub fn validate(&self, source: &str) -> Result<()> {
        let c = Checks { source };
        self.modulus.validate(&c)?;
        self.stages.validate(&c)?;
        self.states.validate(&c)?;
        self.zones.validate(&c)?;
        self.clustering.validate(&c)?;
        self.patterns.validate(&c)
    }
}

/// The checks [`AnalysisConfig::validate`] runs per table; `source` names the file.
struct Checks<'a> {
    source: &'a str,
}

impl Checks<'_> {
    /// The error for `analysis.{key}`.
    fn fail(&self, key: &str, got: String, allowed: &str) -> Error {
        Error::Config {
            file: self.source.to_string(),
            key: format!("analysis.{key}"),
            got,
            allowed: allowed.to_string(),
        }
    }

    /// `v` lies in (0, 1).
    fn frac(&self, key: &str, v: f64) -> Result<()> {
        if v.is_finite() && v > 0.0 && v < 1.0 {
            Ok(())
        } else {
            Err(self.fail(key, v.to_string(), "must be in (0, 1)"))
        }
    }

    /// `v` is finite and > 0.
    fn pos(&self, key: &str, v: f64) -> Result<()> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v.to_string(), "must be finite and > 0"))
        }
    }
}

impl ModulusConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        c.frac("modulus.lower_fraction", self.lower_fraction)?;
        c.frac("modulus.upper_fraction", self.upper_fraction)?;
        if self.lower_fraction >= self.upper_fraction {
            return Err(c.fail(
                "modulus.upper_fraction",
                self.upper_fraction.to_string(),
                "must exceed modulus.lower_fraction",
            ));
        }
        Ok(())
    }
}

impl StageConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        c.frac("stages.stage1_end", self.stage1_end)?;
        c.frac("stages.stage2_end", self.stage2_end)?;
        c.frac("stages.post_peak_end", self.post_peak_end)?;
        c.frac("stages.peak_confirm_drop", self.peak_confirm_drop)?;
        if self.stage1_end >= self.stage2_end {
            return Err(c.fail(
                "stages.stage2_end",
                self.stage2_end.to_string(),
                "must exceed stages.stage1_end",
            ));
        }
        Ok(())
    }
}

impl StateConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        c.frac("states.pre_peak", self.pre_peak)?;
        for (k, v) in self.post_peak.iter().enumerate() {
            c.frac(&format!("states.post_peak[{k}]"), *v)?;
        }
        let pp = self.post_peak;
        if !(pp[0] > pp[1] && pp[1] > pp[2]) {
            return Err(c.fail(
                "states.post_peak",
                format!("{pp:?}"),
                "must be strictly decreasing",
            ));
        }
        Ok(())
    }
}

impl ZoneConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        let b = self.platen_band_fraction;
        if !(b.is_finite() && b > 0.0 && b < 0.5) {
            return Err(c.fail(
                "zones.platen_band_fraction",
                b.to_string(),
                "must be in (0, 0.5)",
            ));
        }
        c.frac("zones.centre_fraction", self.centre_fraction)
    }
}

impl ClusterConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        c.pos("clustering.distance_diameters", self.distance_diameters)?;
        let a = self.angle_deg;
        if !(a.is_finite() && a > 0.0 && a <= 90.0) {
            return Err(c.fail("clustering.angle_deg", a.to_string(), "must be in (0, 90]"));
        }
        Ok(())
    }
}

impl PatternConfig {
    fn validate(&self, c: &Checks) -> Result<()> {
        c.pos("patterns.radius_diameters", self.radius_diameters)?;
        c.pos(
            "patterns.segment_length_diameters",
            self.segment_length_diameters,
        )?;
        c.pos("patterns.min_jump_diameters", self.min_jump_diameters)?;
        let t = self.angle_thresholds_deg;
        if !(t.iter().all(|v| v.is_finite())
            && 0.0 < t[0]
            && t[0] < t[1]
            && t[1] < t[2]
            && t[2] < 180.0)
        {
            return Err(c.fail(
                "patterns.angle_thresholds_deg",
                format!("{t:?}"),
                "must be strictly increasing inside (0, 180)",
            ));
        }
        let sp = self.opening_sliding_split_deg;
        if !(sp.is_finite() && sp > 0.0 && sp < 180.0) {
            return Err(c.fail(
                "patterns.opening_sliding_split_deg",
                sp.to_string(),
                "must be in (0, 180)",
            ));
        }
        if self.min_side_particles == 0 {
            return Err(c.fail("patterns.min_side_particles", "0".into(), "must be >= 1"));
        }
        if let DisplacementWindow::LastFrames(0) = self.window {
            return Err(c.fail(
                "patterns.window",
                "{ last_frames = 0 }".into(),
                "last_frames must be >= 1",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_empty_file_gives_defaults() {
        AnalysisConfig::default().validate("x").unwrap();
        let c = AnalysisConfig::from_toml("", "empty").unwrap();
        assert_eq!(c, AnalysisConfig::default());
        assert_eq!(c.patterns.angle_thresholds_deg, [20.0, 70.0, 120.0]);
        assert_eq!(c.modulus.lower_fraction, 0.30);
    }

    #[test]
    fn example_file_states_the_defaults() {
        let c = AnalysisConfig::from_toml(
            include_str!("../../pipelines/analysis.toml"),
            "pipelines/analysis.toml",
        )
        .unwrap();
        assert_eq!(c, AnalysisConfig::default());
        assert_eq!(AnalysisConfig::load(None).unwrap(), c);
    }

    #[test]
    fn partial_file_and_window_forms() {
        let c = AnalysisConfig::from_toml(
            "[analysis.patterns]\nwindow = { last_frames = 4 }\n[analysis.stages]\nstage1_end = 0.4\n",
            "t",
        )
        .unwrap();
        assert_eq!(c.patterns.window, DisplacementWindow::LastFrames(4));
        assert_eq!(c.stages.stage1_end, 0.4);
        assert_eq!(c.stages.stage2_end, 0.8);
        let c = AnalysisConfig::from_toml(
            "[analysis.patterns]\nwindow = \"since_previous_state\"\n",
            "t",
        )
        .unwrap();
        assert_eq!(c.patterns.window, DisplacementWindow::SincePreviousState);
    }

    #[test]
    fn bad_values_name_the_key() {
        let e = AnalysisConfig::from_toml("[analysis.stages]\nstage1_end = 0.9\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("analysis.stages.stage2_end"), "{e}");
        let e = AnalysisConfig::from_toml(
            "[analysis.patterns]\nangle_thresholds_deg = [70, 20, 120]\n",
            "f",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("angle_thresholds_deg"), "{e}");
        let e = AnalysisConfig::from_toml("[analysis]\nbogus = 1\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        assert!(
            AnalysisConfig::from_toml("[analysis.states]\npost_peak = [0.5, 0.7, 0.9]\n", "f")
                .is_err()
        );
    }
}
