//! Scenario files (`scenarios/*.toml`): which vehicle, on which road, doing which manoeuvre, driven how.
//!
//! Keys and ranges are those of CONTRACT.md. Unknown keys are refused, and every refusal names the
//! file, the key and the reason.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Checker, LoadError, Problem, parse_toml, read_toml};
use crate::vehicle::VehicleFile;

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Vehicle file, relative to the scenario's folder or absolute.
    pub vehicle: PathBuf,
    /// Length of the run, s.
    pub duration_s: f64,
    /// The road.
    #[serde(default)]
    pub road: RoadSection,
    /// What the vehicle is asked to do.
    pub maneuver: Maneuver,
    /// The built-in driver.
    pub driver: DriverSection,
    /// How the steering-wheel angle is turned into wheel angles.
    #[serde(default)]
    pub steering: SteeringModeSection,
    /// The ground (default: the flat plane of `road.mu`).
    #[serde(default)]
    pub ground: GroundSection,
    /// What the seed reports for this scenario, to validate against.
    pub seed: Option<SeedReference>,
    /// The sensors (`[sensors]`: a preset, a seed, overrides; see `sensors.rs`); none without.
    pub sensors: Option<toml::Table>,
    /// The vehicles of a fleet (`[[fleet]]`); none: the single vehicle `secv` of today.
    #[serde(default)]
    pub fleet: Vec<FleetEntry>,
    /// The scenario file itself.
    #[serde(skip)]
    pub path: PathBuf,
}

/// Most vehicles one fleet may hold.
pub const MAX_FLEET: usize = 20_000;

/// One `[[fleet]]` entry: a vehicle of a fleet, where it starts and what drives it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetEntry {
    /// Its id, the `<id>` of its keys `secv/<id>/…` (ASCII letters, digits, `-`, `_`).
    pub id: String,
    /// Its vehicle file, relative to the scenario's folder (default: the scenario's `vehicle`).
    pub file: Option<PathBuf>,
    /// Where it starts: `[x_m, y_m, yaw_deg]` in the world (default the origin, heading +x);
    /// its manoeuvre's course is laid out from there.
    #[serde(default)]
    pub start: [f64; 3],
    /// Its own built-in driver (default: the scenario's `[driver]`).
    pub driver: Option<DriverSection>,
    /// Its own manoeuvre (default: the scenario's `[maneuver]`).
    pub maneuver: Option<Maneuver>,
    /// Driven by external controllers only: the built-in driver never drives it (it stands
    /// braked until a controller commands it).
    #[serde(default)]
    pub external: bool,
}

impl FleetEntry {
    /// Its vehicle file's path, resolved against the scenario's folder (the scenario's
    /// vehicle when it names none).
    pub fn vehicle_path(&self, scenario: &ScenarioFile) -> PathBuf {
        match &self.file {
            Some(f) if f.is_absolute() => f.clone(),
            Some(f) => scenario
                .path
                .parent()
                .unwrap_or_else(|| Path::new("."))
                .join(f),
            None => scenario.vehicle_path(),
        }
    }
}

/// The seed's reported results for a scenario (see `shared/reference/TARGETS.md`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedReference {
    /// Where the numbers come from.
    pub source: String,
    /// Simulated mean longitudinal speed, km/h.
    pub sim_mean_speed_kmh: Option<f64>,
    /// Simulated peak yaw rate, deg/s.
    pub sim_peak_yaw_rate_deg_s: Option<f64>,
    /// Simulated peak wheel angle of axle 1 left, deg.
    pub sim_peak_wheel_angle_1l_deg: Option<f64>,
    /// Measured mean longitudinal speed, km/h.
    pub exp_mean_speed_kmh: Option<f64>,
    /// Measured peak yaw rate, deg/s.
    pub exp_peak_yaw_rate_deg_s: Option<f64>,
    /// Measured peak wheel angle of axle 1 left, deg.
    pub exp_peak_wheel_angle_1l_deg: Option<f64>,
}

/// `[ground]`: what the wheels drive on besides the flat plane. Every key is optional; with
/// none the ground is the flat plane of `road.mu`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundSection {
    /// Grade, %: the ground rises along +x by this many metres per 100 m.
    #[serde(default)]
    pub grade_pct: f64,
    /// Cross slope, %: the ground rises toward +y.
    #[serde(default)]
    pub cross_slope_pct: f64,
    /// Features on the course, summed.
    #[serde(default)]
    pub feature: Vec<FeatureSection>,
    /// A random road profile.
    pub roughness: Option<RoughnessSection>,
    /// Friction patches; a later patch wins where two overlap.
    #[serde(default)]
    pub patch: Vec<PatchSection>,
    /// A height field from a file.
    pub heightmap: Option<HeightmapSection>,
}

/// `[ground.heightmap]`: heights sampled on a grid, from a CSV file (metres, one row of the grid
/// per line, x along a row) or a 16-bit grayscale PNG (0 to 65535 over `height_scale_m`; the
/// image's first row is the grid's first, y = origin). Bilinear between samples, level outside.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightmapSection {
    /// The file, relative to the scenario's folder (`.csv` or `.png`).
    pub file: PathBuf,
    /// Distance between samples, m.
    pub cell_m: f64,
    /// Where the first sample lies, m (x, y).
    #[serde(default)]
    pub origin_m: [f64; 2],
    /// The height of a PNG's 65535, m (a CSV's values are metres).
    #[serde(default = "default_height_scale")]
    pub height_scale_m: f64,
    /// The decoded grid (filled when the scenario is loaded; not a key).
    #[serde(skip)]
    pub grid: Option<std::sync::Arc<HeightGrid>>,
}

fn default_height_scale() -> f64 {
    1.0
}

/// Most samples a height map may have (2048 × 2048, 32 MiB of heights), refused before the
/// grid is allocated.
pub const MAX_HEIGHTMAP_SAMPLES: usize = 2048 * 2048;
/// Most bytes a height-map file may have.
pub const MAX_HEIGHTMAP_BYTES: u64 = 64 << 20;

/// A decoded height map.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightGrid {
    /// Samples along x.
    pub nx: usize,
    /// Samples along y.
    pub ny: usize,
    /// Heights, m, row by row (`heights_m[j * nx + i]`).
    pub heights_m: Vec<f64>,
}

impl HeightmapSection {
    /// Decodes a height-map file's bytes (`file` says CSV or PNG); errors name `path` and the key.
    pub fn decode(&self, path: &Path, bytes: &[u8]) -> Result<HeightGrid, LoadError> {
        let bad = |reason: String| LoadError::invalid(path, "ground.heightmap.file", reason);
        if bytes.len() as u64 > MAX_HEIGHTMAP_BYTES {
            return Err(bad(format!(
                "{} bytes: at most {MAX_HEIGHTMAP_BYTES}",
                bytes.len()
            )));
        }
        let ext = self
            .file
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        let grid = match ext.as_deref() {
            Some("csv") => {
                let text =
                    std::str::from_utf8(bytes).map_err(|e| bad(format!("not UTF-8: {e}")))?;
                let mut heights = Vec::new();
                let (mut nx, mut ny) = (0usize, 0usize);
                for (line_no, line) in text.lines().enumerate() {
                    let line = line.trim();
                    if line.is_empty() || line.starts_with('#') {
                        continue;
                    }
                    let before = heights.len();
                    for cell in line.split(',') {
                        let v: f64 = cell.trim().parse().map_err(|_| {
                            bad(format!(
                                "line {}: {:?} is not a number",
                                line_no + 1,
                                cell.trim()
                            ))
                        })?;
                        if !v.is_finite() {
                            return Err(bad(format!("line {}: {v} is not finite", line_no + 1)));
                        }
                        heights.push(v);
                        if heights.len() > MAX_HEIGHTMAP_SAMPLES {
                            return Err(bad(format!("more than {MAX_HEIGHTMAP_SAMPLES} samples")));
                        }
                    }
                    let row = heights.len() - before;
                    if ny == 0 {
                        nx = row;
                    } else if row != nx {
                        return Err(bad(format!(
                            "line {}: {row} values, the first row had {nx}",
                            line_no + 1
                        )));
                    }
                    ny += 1;
                }
                HeightGrid {
                    nx,
                    ny,
                    heights_m: heights,
                }
            }
            Some("png") => {
                let decoder = png::Decoder::new_with_limits(
                    std::io::Cursor::new(bytes),
                    png::Limits {
                        bytes: 4 * MAX_HEIGHTMAP_SAMPLES,
                    },
                );
                let mut reader = decoder
                    .read_info()
                    .map_err(|e| bad(format!("not a PNG it can read: {e}")))?;
                let info = reader.info();
                let (w, h) = (info.width as usize, info.height as usize);
                if info.color_type != png::ColorType::Grayscale
                    || info.bit_depth != png::BitDepth::Sixteen
                {
                    return Err(bad(format!(
                        "a {:?} PNG of {:?} bits: a height map is 16-bit grayscale",
                        info.color_type, info.bit_depth
                    )));
                }
                if w.saturating_mul(h) > MAX_HEIGHTMAP_SAMPLES {
                    return Err(bad(format!(
                        "{w} × {h} samples: at most {MAX_HEIGHTMAP_SAMPLES}"
                    )));
                }
                let mut buf = vec![0u8; 2 * w * h];
                reader
                    .next_frame(&mut buf)
                    .map_err(|e| bad(format!("cannot decode: {e}")))?;
                let scale = self.height_scale_m / 65535.0;
                HeightGrid {
                    nx: w,
                    ny: h,
                    heights_m: buf
                        .chunks_exact(2)
                        .map(|b| f64::from(u16::from_be_bytes([b[0], b[1]])) * scale)
                        .collect(),
                }
            }
            _ => return Err(bad("the file must end in .csv or .png".into())),
        };
        if grid.nx < 2 || grid.ny < 2 {
            return Err(bad(format!(
                "{} × {} samples: at least 2 × 2",
                grid.nx, grid.ny
            )));
        }
        Ok(grid)
    }
}

/// Most features and patches a ground may have (a scenario file is small; this keeps a broken
/// one from growing the per-wheel query without bound).
pub const MAX_GROUND_ITEMS: usize = 256;

/// `[[ground.feature]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureSection {
    /// `bump`, `pothole`, `step`, `ramp` or `trench`.
    pub kind: FeatureKind,
    /// Where it starts (a step: where its edge is), m along x.
    pub x_m: f64,
    /// Its length along x, m (bump, pothole, ramp).
    #[serde(default)]
    pub length_m: f64,
    /// Height (bump: at its middle; step: the rise, negative a drop; ramp: the rise), m.
    #[serde(default)]
    pub height_m: f64,
    /// Depth of a pothole, m.
    #[serde(default)]
    pub depth_m: f64,
    /// Length over which a step's edge is rounded, m (default 0.01: a 1 cm half-cosine).
    #[serde(default = "default_rounding")]
    pub rounding_m: f64,
    /// `left` (y ≥ 0) or `right` (y ≤ 0); across the whole width when absent.
    pub side: Option<Side>,
    /// Least y it covers, m (with `y_max_m`, instead of `side`).
    pub y_min_m: Option<f64>,
    /// Greatest y it covers, m.
    pub y_max_m: Option<f64>,
}

fn default_rounding() -> f64 {
    0.01
}

/// What a feature is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeatureKind {
    /// A cosine bump.
    Bump,
    /// A cosine dip.
    Pothole,
    /// A rounded step up or down.
    Step,
    /// A straight ramp, level at its top.
    Ramp,
    /// A trench: `length_m` wide, `depth_m` deep, bridged by the wheel where it is narrow.
    Trench,
}

/// A side of the course.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// y ≥ 0.
    Left,
    /// y ≤ 0.
    Right,
}

/// `[ground.roughness]`: an ISO 8608 road profile.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoughnessSection {
    /// ISO 8608 class, `A` to `H`.
    pub class: char,
    /// Seed of the profile's random phases.
    #[serde(default)]
    pub seed: u64,
    /// The road is the full-size one scaled down by this factor, as the vehicle is (lengths and
    /// heights divided by it): 6 for the SECV's 1:6. 1 gives the standard's road itself.
    #[serde(default = "default_road_scale")]
    pub scale: f64,
    /// Length of the profile from x = 0, m (beyond it the road is level).
    #[serde(default = "default_rough_length")]
    pub length_m: f64,
    /// The band of spatial frequencies at full size, cycles/m (default ISO 8608's 0.011-2.83).
    #[serde(default = "default_band")]
    pub band_cycles_per_m: [f64; 2],
}

fn default_road_scale() -> f64 {
    6.0
}
fn default_rough_length() -> f64 {
    100.0
}
fn default_band() -> [f64; 2] {
    [0.011, 2.83]
}

/// `[[ground.patch]]`: a box of friction.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchSection {
    /// Its friction coefficient.
    pub mu: f64,
    /// Box, m, world axes (absent: unbounded on that side).
    pub x_min_m: Option<f64>,
    /// See `x_min_m`.
    pub x_max_m: Option<f64>,
    /// See `x_min_m`.
    pub y_min_m: Option<f64>,
    /// See `x_min_m`.
    pub y_max_m: Option<f64>,
}

impl GroundSection {
    /// Whether it has heights above its plane (features, a road profile or a height map), as
    /// the model's `Ground::has_heights` says of the ground built from it: a slope alone is the
    /// frame, and friction patches have no height.
    pub fn has_heights(&self) -> bool {
        !self.feature.is_empty() || self.roughness.is_some() || self.heightmap.is_some()
    }

    /// Whether it is the flat plane.
    pub fn is_flat(&self) -> bool {
        self.grade_pct == 0.0
            && self.cross_slope_pct == 0.0
            && self.feature.is_empty()
            && self.roughness.is_none()
            && self.patch.is_empty()
            && self.heightmap.is_none()
    }

    /// The ground in a line: `flat`, or its parts (`grade 30 %, 2 features, ISO 8608 class C,
    /// height map maps/x.csv, 1 friction patch`).
    pub fn describe(&self) -> String {
        if self.is_flat() {
            return "flat".into();
        }
        let mut parts = Vec::new();
        if self.grade_pct != 0.0 {
            parts.push(format!("grade {} %", self.grade_pct));
        }
        if self.cross_slope_pct != 0.0 {
            parts.push(format!("cross slope {} %", self.cross_slope_pct));
        }
        let n =
            |k: usize, one: &str, many: &str| format!("{k} {}", if k == 1 { one } else { many });
        if !self.feature.is_empty() {
            parts.push(n(self.feature.len(), "feature", "features"));
        }
        if let Some(r) = &self.roughness {
            parts.push(format!("ISO 8608 class {}", r.class));
        }
        if let Some(h) = &self.heightmap {
            parts.push(format!("height map {}", h.file.display()));
        }
        if !self.patch.is_empty() {
            parts.push(n(self.patch.len(), "friction patch", "friction patches"));
        }
        parts.join(", ")
    }

    fn check(&self, c: &mut Checker) {
        c.within("ground.grade_pct", self.grade_pct, -100.0, 100.0);
        c.within(
            "ground.cross_slope_pct",
            self.cross_slope_pct,
            -100.0,
            100.0,
        );
        if self.feature.len() > MAX_GROUND_ITEMS {
            c.fail(
                "ground.feature",
                format!(
                    "{} features: at most {MAX_GROUND_ITEMS}",
                    self.feature.len()
                ),
            );
        }
        if self.patch.len() > MAX_GROUND_ITEMS {
            c.fail(
                "ground.patch",
                format!("{} patches: at most {MAX_GROUND_ITEMS}", self.patch.len()),
            );
        }
        for (i, f) in self.feature.iter().enumerate() {
            let key = |k: &str| format!("ground.feature[{i}].{k}");
            c.within(&key("x_m"), f.x_m, -1e6, 1e6);
            match f.kind {
                FeatureKind::Bump | FeatureKind::Ramp => {
                    c.within(&key("length_m"), f.length_m, 1e-3, 1e4);
                    c.within(&key("height_m"), f.height_m, -10.0, 10.0);
                }
                FeatureKind::Pothole | FeatureKind::Trench => {
                    c.within(&key("length_m"), f.length_m, 1e-3, 1e4);
                    c.within(&key("depth_m"), f.depth_m, 0.0, 10.0);
                }
                FeatureKind::Step => {
                    c.within(&key("height_m"), f.height_m, -10.0, 10.0);
                    c.within(&key("rounding_m"), f.rounding_m, 1e-3, 10.0);
                }
            }
            match (f.side, f.y_min_m, f.y_max_m) {
                (Some(_), Some(_), _) | (Some(_), _, Some(_)) => c.fail(
                    &key("side"),
                    "give side or y_min_m/y_max_m, not both".into(),
                ),
                (None, lo, hi) => {
                    if let Some(lo) = lo {
                        c.within(&key("y_min_m"), lo, -1e6, 1e6);
                    }
                    if let Some(hi) = hi {
                        c.within(&key("y_max_m"), hi, -1e6, 1e6);
                    }
                    if let (Some(lo), Some(hi)) = (lo, hi)
                        && lo > hi
                    {
                        c.fail(&key("y_min_m"), format!("{lo} is above y_max_m {hi}"));
                    }
                }
                _ => {}
            }
        }
        if let Some(r) = &self.roughness {
            if !('A'..='H').contains(&r.class) {
                c.fail(
                    "ground.roughness.class",
                    format!("{:?}: ISO 8608 classes are A to H", r.class),
                );
            }
            c.within("ground.roughness.scale", r.scale, 1.0, 100.0);
            c.within("ground.roughness.length_m", r.length_m, 1.0, 10_000.0);
            let [lo, hi] = r.band_cycles_per_m;
            c.within("ground.roughness.band_cycles_per_m", lo, 1e-3, 100.0);
            c.within("ground.roughness.band_cycles_per_m", hi, 1e-3, 100.0);
            if lo >= hi {
                c.fail(
                    "ground.roughness.band_cycles_per_m",
                    format!("[{lo}, {hi}]: the first must be below the second"),
                );
            }
        }
        if let Some(h) = &self.heightmap {
            let ext = h
                .file
                .extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase());
            if !matches!(ext.as_deref(), Some("csv" | "png")) {
                c.fail(
                    "ground.heightmap.file",
                    format!("{}: the file must end in .csv or .png", h.file.display()),
                );
            }
            c.within("ground.heightmap.cell_m", h.cell_m, 1e-4, 1e3);
            c.within("ground.heightmap.origin_m", h.origin_m[0], -1e6, 1e6);
            c.within("ground.heightmap.origin_m", h.origin_m[1], -1e6, 1e6);
            c.within(
                "ground.heightmap.height_scale_m",
                h.height_scale_m,
                1e-6,
                1e3,
            );
        }
        for (i, p) in self.patch.iter().enumerate() {
            let key = |k: &str| format!("ground.patch[{i}].{k}");
            c.within(&key("mu"), p.mu, 0.0, 2.0);
            for (k, v) in [
                ("x_min_m", p.x_min_m),
                ("x_max_m", p.x_max_m),
                ("y_min_m", p.y_min_m),
                ("y_max_m", p.y_max_m),
            ] {
                if let Some(v) = v {
                    c.within(&key(k), v, -1e6, 1e6);
                }
            }
        }
    }
}

/// The road: flat, with one friction coefficient.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSection {
    /// Tire-road friction coefficient (default 0.8, as in the seed's tests).
    #[serde(default = "default_mu")]
    pub mu: f64,
}

fn default_mu() -> f64 {
    0.8
}

impl Default for RoadSection {
    fn default() -> Self {
        RoadSection { mu: default_mu() }
    }
}

/// Left or right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Counter-clockwise seen from above.
    Left,
    /// Clockwise seen from above.
    Right,
}

impl Direction {
    /// +1 for left, −1 for right.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Left => 1.0,
            Direction::Right => -1.0,
        }
    }
}

/// The manoeuvre, chosen by `maneuver.kind`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Maneuver {
    /// Drive straight along +x for `length_m`.
    Straight {
        /// Length of the straight, m.
        length_m: f64,
    },
    /// Drive a circle of `radius_m` starting at the origin heading +x.
    ConstantRadius {
        /// Radius of the path, m.
        radius_m: f64,
        /// Which way the circle turns.
        direction: Direction,
    },
    /// Drive straight, then hold the steering wheel at `steering_wheel_deg` from `at_s` on (open loop).
    StepSteer {
        /// Steering-wheel angle, deg (positive turns left).
        steering_wheel_deg: f64,
        /// Time of the step, s.
        at_s: f64,
    },
    /// A double lane change through cones, closed loop (the driver follows the lanes).
    DoubleLaneChange {
        /// The layout the cones follow.
        standard: DlcStandard,
        /// Total course length, m (required for `iso3888-2-scaled`; 20.16 for the seed).
        length_m: Option<f64>,
        /// Lateral displacement of the side lane, m (required for `iso3888-2-scaled`; 1.8 for
        /// the seed), read as `offset_is` says.
        offset_m: Option<f64>,
        /// What `offset_m` measures: the shift of the lanes' centre lines (the default), or the
        /// span of the course across its outer cone rows.
        #[serde(default)]
        offset_is: OffsetReading,
        /// Straight run-up before the first gate, m (default 4 m: the vehicle reaches its speed).
        #[serde(default = "default_run_up")]
        run_up_m: f64,
        /// Straight run-out after the last gate before the driver stops, m (default 0): a
        /// convoy's leader drives on until its column has passed the course.
        #[serde(default)]
        run_out_m: f64,
    },
    /// Weave through a line of cones, closed loop.
    Slalom {
        /// Distance between cones, m.
        cone_spacing_m: f64,
        /// Number of cones.
        cones: u32,
        /// Lateral amplitude of the reference path, m.
        amplitude_m: f64,
        /// Straight run-up before the first cone, m.
        #[serde(default = "default_run_up")]
        run_up_m: f64,
    },
    /// Drive straight, then ramp the steering wheel to `steering_wheel_deg` and hold (open loop).
    JTurn {
        /// Steering-wheel angle, deg (positive turns left).
        steering_wheel_deg: f64,
        /// Start of the ramp, s.
        at_s: f64,
        /// Steering-wheel rate of the ramp, deg/s.
        rate_deg_s: f64,
    },
    /// NHTSA-style fishhook: ramp to `steering_wheel_deg`, hold `dwell_s`, ramp to the opposite
    /// angle and hold (open loop).
    Fishhook {
        /// First steering-wheel angle, deg (positive turns left first).
        steering_wheel_deg: f64,
        /// Start of the first ramp, s.
        at_s: f64,
        /// Steering-wheel rate of the ramps, deg/s.
        rate_deg_s: f64,
        /// Hold at the first angle, s.
        dwell_s: f64,
    },
    /// FMVSS 126 style sine with dwell: three quarters of a sine, a dwell at its second peak,
    /// then the last quarter back to zero (open loop).
    SineWithDwell {
        /// Steering-wheel amplitude, deg (positive turns left first).
        amplitude_deg: f64,
        /// Frequency of the sine, Hz (0.7 in FMVSS 126).
        frequency_hz: f64,
        /// Dwell at the second peak, s (0.5 in FMVSS 126).
        dwell_s: f64,
        /// Start, s.
        at_s: f64,
    },
}

fn default_run_up() -> f64 {
    4.0
}

/// What a double lane change's `offset_m` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OffsetReading {
    /// The lateral shift between the entry lane's centre line and the side lane's.
    #[default]
    CentreLine,
    /// The span across the course from the entry lane's outer cone row (the side away from the
    /// side lane) to the side lane's outer cone row: the centre lines then lie half of each
    /// lane's width closer together.
    ConeSpan,
}

/// Cone layouts of the double lane change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DlcStandard {
    /// ISO 3888-2's sections and lane widths, stretched to `length_m` and `offset_m` (the seed's
    /// scaled course).
    #[serde(rename = "iso3888-2-scaled")]
    Iso3888_2Scaled,
    /// ISO 3888-2 at full size (61 m).
    #[serde(rename = "iso3888-2")]
    Iso3888_2,
    /// ISO 3888-1 at full size (110 m, 3.5 m offset).
    #[serde(rename = "iso3888-1")]
    Iso3888_1,
    /// The NATO AVTP 03-160 double lane change at full size (112.2 m), as Project Chrono lays
    /// it out for its FED-alpha NATO test.
    #[serde(rename = "nato-avtp-03-160")]
    NatoAvtp03_160,
}

/// Steering modes of the eight-wheel-steer SECV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SteeringMode {
    /// Multi-axle Ackermann on axles 1-2, axles 3-4 fixed (the seed's conventional mode).
    #[default]
    FrontTwoAxle,
    /// All eight wheels, front and rear counter-steering about the middle of the wheelbase.
    AllWheelCounter,
    /// All eight wheels at the same angle: the vehicle translates sideways without yawing.
    Crab,
    /// Axles 1, 2 and 4 steer about the line of the fixed third axle.
    FixedThirdAxle,
    /// Only the fourth axle steers, about the centroid of axles 1-3.
    FourthAxle,
}

/// `[steering]` of a scenario.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SteeringModeSection {
    /// Steering mode (default `front-two-axle`).
    #[serde(default)]
    pub mode: SteeringMode,
}

/// How the onboard controller turns a speed demand into the eight motors' currents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PowertrainKind {
    /// The seed's Simulink architecture (§2.3): one speed loop on the vehicle's speed gives one
    /// mean current, and every motor gets it.
    #[default]
    SeedMeanCurrent,
    /// The real SECV's (§3.1): eight closed speed loops, one per wheel on its encoder, as the
    /// Roboteq controllers run them. Each wheel's target is the ground speed its position asks
    /// for in the turn the steering commands (faster outside, slower inside), and each loop sets
    /// its own motor's current with the speed gains of `[driver]`.
    PerWheelSpeed,
}

/// `[driver]`: the built-in driver and the seed's powertrain controller.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverSection {
    /// The onboard controller's architecture (default `seed-mean-current`).
    #[serde(default)]
    pub powertrain: PowertrainKind,
    /// Target speed for the PD(+I) speed controller, km/h.
    pub speed_kmh: Option<f64>,
    /// Open-loop throttle, 0..1 of the motors' maximum current (used when no speed is set).
    pub throttle: Option<f64>,
    /// Proportional gain of the speed controller, A of mean motor current per m/s of error.
    #[serde(default = "default_kp")]
    pub speed_kp_a_per_mps: f64,
    /// Integral gain, A per m of accumulated speed error; 0 gives the seed's pure PD.
    ///
    /// The default is not 0, on purpose. A pure PD holds a speed only by an error: at 1 km/h the
    /// SECV needs about 0.4 A a motor against rolling resistance and the motors' no-load
    /// current, which a proportional gain of 40 A per m/s buys with an error of 0.01 m/s, 3.6 %
    /// of 0.28 m/s. The seed's TruckSim run held 1.00 and 2.00 km/h exactly (TARGETS.md), which
    /// its PD cannot have done without a feed-forward or integral part it does not describe;
    /// the integral term stands in for it. Set 0 here for the seed's controller as written.
    #[serde(default = "default_ki")]
    pub speed_ki_a_per_m: f64,
    /// Derivative gain, A per m/s² of error rate.
    #[serde(default = "default_kd")]
    pub speed_kd_a_per_mps2: f64,
    /// Largest rate at which the speed target moves toward `speed_kmh`, m/s² (a driver does not
    /// ask for full speed at once).
    #[serde(default = "default_ramp")]
    pub speed_ramp_mps2: f64,
    /// Preview time of the path follower, s.
    #[serde(default = "default_preview_s")]
    pub preview_time_s: f64,
    /// Shortest preview distance of the path follower, m.
    #[serde(default = "default_preview_min_m")]
    pub preview_min_m: f64,
    /// Share of a lane's slack (the width the vehicle and the cones leave) that the driver's
    /// line through a cone course may use, 0 to 1: 0 holds the lanes' centre lines, 1 lets the
    /// vehicle graze the cones.
    ///
    /// The default, 0.5, is chosen a priori, not fitted: the line (the least-jerk one within
    /// the bounds) uses half of the slack to flatten the lane changes and keeps the other half
    /// as clearance for what the line cannot know in advance, the follower's own tracking error
    /// and the body's swing about its reference point, which at the SECV's scale are of the
    /// same order as the slack itself (a 0.6 m preview cuts a 0.3 1/m arc by about
    /// `preview² · curvature / 2` = 5 cm; the rear overhang swings out by about
    /// `curvature · length² / 8` = 4 cm, against 4-17 cm of slack per side).
    #[serde(default = "default_lane_use")]
    pub lane_use: f64,
    /// Rate at which the path follower looks at the road and chooses its steering, Hz; it
    /// holds that steering until its next look. Open-loop steering programmes run every tick.
    ///
    /// The default, 100 Hz, is a hundred times the crossover frequency of a person steering (about
    /// 1 Hz, McRuer's crossover model of manual control) and ten times the body's yaw and roll
    /// modes; a path follower at the tick rate (1 kHz) only adds cost. Set 1000 for one.
    #[serde(default = "default_update_hz")]
    pub update_hz: f64,
}

fn default_kp() -> f64 {
    40.0
}
fn default_ki() -> f64 {
    200.0
}
fn default_kd() -> f64 {
    0.0
}
fn default_ramp() -> f64 {
    0.5
}
fn default_preview_s() -> f64 {
    1.2
}
fn default_update_hz() -> f64 {
    100.0
}
fn default_lane_use() -> f64 {
    0.5
}
fn default_preview_min_m() -> f64 {
    0.6
}

impl ScenarioFile {
    /// Reads and checks a scenario file (not yet its vehicle file).
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let mut s: ScenarioFile = read_toml(path)?;
        s.path = path.to_path_buf();
        s.check()?;
        s.sensors_config(crate::sensors::SECV_PRESET)?;
        if let Some(file) = s.heightmap_path() {
            let too_big = |n: u64| {
                LoadError::invalid(
                    &file,
                    "ground.heightmap.file",
                    format!("{n} bytes: at most {MAX_HEIGHTMAP_BYTES}"),
                )
            };
            let len = std::fs::metadata(&file)
                .map_err(|e| {
                    LoadError::invalid(&file, "ground.heightmap.file", format!("cannot read: {e}"))
                })?
                .len();
            if len > MAX_HEIGHTMAP_BYTES {
                return Err(too_big(len));
            }
            let bytes = std::fs::read(&file).map_err(|e| {
                LoadError::invalid(&file, "ground.heightmap.file", format!("cannot read: {e}"))
            })?;
            s.attach_heightmap(&bytes)?;
        }
        Ok(s)
    }

    /// The height-map file the ground names, resolved against the scenario's folder.
    pub fn heightmap_path(&self) -> Option<PathBuf> {
        let h = self.ground.heightmap.as_ref()?;
        Some(
            self.path
                .parent()
                .map_or_else(|| h.file.clone(), |d| d.join(&h.file)),
        )
    }

    /// Decodes the named height map from its file's bytes (read by whoever read the scenario:
    /// [`ScenarioFile::load`] from disk, a tape's world from the tape).
    pub fn attach_heightmap(&mut self, bytes: &[u8]) -> Result<(), LoadError> {
        let path = self.heightmap_path().unwrap_or_else(|| self.path.clone());
        if let Some(h) = self.ground.heightmap.as_mut() {
            h.grid = Some(std::sync::Arc::new(h.decode(&path, bytes)?));
        }
        Ok(())
    }

    /// Parses and checks scenario text as if it had been read from `path` (relative vehicle
    /// paths resolve against `path`'s folder).
    pub fn parse(path: &Path, text: &str) -> Result<Self, LoadError> {
        let mut s: ScenarioFile = parse_toml(path, text)?;
        s.path = path.to_path_buf();
        s.check()?;
        s.sensors_config(crate::sensors::SECV_PRESET)?;
        Ok(s)
    }

    /// The sensors the scenario fits, resolved over their preset (whose text is
    /// `preset_text`: the built-in one, or a tape's); `None` without a `[sensors]` section.
    pub fn sensors_config(
        &self,
        preset_text: &str,
    ) -> Result<Option<crate::sensors::SensorsConfig>, LoadError> {
        self.sensors
            .as_ref()
            .map(|t| crate::sensors::SensorsConfig::resolve(&self.path, t, preset_text))
            .transpose()
    }

    /// The vehicle file's path, resolved against the scenario's folder.
    pub fn vehicle_path(&self) -> PathBuf {
        if self.vehicle.is_absolute() {
            self.vehicle.clone()
        } else {
            self.path
                .parent()
                .unwrap_or(Path::new("."))
                .join(&self.vehicle)
        }
    }

    /// Reads the vehicle file this scenario names.
    pub fn load_vehicle(&self) -> Result<VehicleFile, LoadError> {
        VehicleFile::load(&self.vehicle_path())
    }

    /// Checks ranges and that the driver is told either a speed or a throttle.
    pub fn check(&self) -> Result<(), LoadError> {
        self.check_one()?;
        self.check_fleet()
    }

    /// The scenario one entry of its fleet runs: its own driver and manoeuvre in place of the
    /// scenario's, and no fleet.
    pub fn for_entry(&self, entry: &FleetEntry) -> ScenarioFile {
        ScenarioFile {
            maneuver: entry
                .maneuver
                .clone()
                .unwrap_or_else(|| self.maneuver.clone()),
            driver: entry.driver.clone().unwrap_or_else(|| self.driver.clone()),
            fleet: Vec::new(),
            ..self.clone()
        }
    }

    fn check_fleet(&self) -> Result<(), LoadError> {
        if self.fleet.len() > MAX_FLEET {
            return Err(LoadError::invalid(
                &self.path,
                "fleet",
                format!("{} vehicles: at most {MAX_FLEET}", self.fleet.len()),
            ));
        }
        let mut ids = std::collections::HashSet::new();
        for (i, e) in self.fleet.iter().enumerate() {
            let key = |k: &str| format!("fleet[{i}].{k}");
            if e.id == crate::keys::FLEET {
                return Err(LoadError::invalid(
                    &self.path,
                    key("id"),
                    "`fleet` names the fleet's own keys (secv/fleet/...), not a vehicle",
                ));
            }
            if let Err(bad) = crate::keys::VehicleId::new(&e.id) {
                return Err(LoadError::invalid(&self.path, key("id"), bad.to_string()));
            }
            if !ids.insert(e.id.as_str()) {
                return Err(LoadError::invalid(
                    &self.path,
                    key("id"),
                    format!("`{}` is the id of an earlier entry", e.id),
                ));
            }
            let mut c = Checker::new(&self.path);
            c.within(&key("start[0]"), e.start[0], -1e6, 1e6);
            c.within(&key("start[1]"), e.start[1], -1e6, 1e6);
            c.within(&key("start[2]"), e.start[2], -3600.0, 3600.0);
            c.finish()?;
            if e.driver.is_some() || e.maneuver.is_some() {
                // Its own driver and manoeuvre meet the checks of the scenario's, under its key.
                self.for_entry(e).check_one().map_err(|err| match err {
                    LoadError::Invalid { path, problem } => LoadError::Invalid {
                        path,
                        problem: Problem {
                            key: key(&problem.key),
                            ..problem
                        },
                    },
                    other => other,
                })?;
            }
        }
        Ok(())
    }

    fn check_one(&self) -> Result<(), LoadError> {
        let mut c = Checker::new(&self.path);
        c.within("duration_s", self.duration_s, 0.001, 86_400.0);
        c.within("road.mu", self.road.mu, 0.05, 2.0);
        self.ground.check(&mut c);
        match &self.maneuver {
            Maneuver::Straight { length_m } => c.positive("maneuver.length_m", *length_m),
            Maneuver::ConstantRadius { radius_m, .. } => {
                c.within("maneuver.radius_m", *radius_m, 0.5, 10_000.0)
            }
            Maneuver::StepSteer {
                steering_wheel_deg,
                at_s,
            } => {
                c.within(
                    "maneuver.steering_wheel_deg",
                    *steering_wheel_deg,
                    -720.0,
                    720.0,
                );
                c.within("maneuver.at_s", *at_s, 0.0, self.duration_s);
            }
            Maneuver::DoubleLaneChange {
                standard,
                length_m,
                offset_m,
                run_up_m,
                run_out_m,
                ..
            } => {
                match (standard, length_m, offset_m) {
                    (DlcStandard::Iso3888_2Scaled, None, _) => c.fail(
                        "maneuver.length_m",
                        "missing: iso3888-2-scaled needs the course length".into(),
                    ),
                    (DlcStandard::Iso3888_2Scaled, _, None) => c.fail(
                        "maneuver.offset_m",
                        "missing: iso3888-2-scaled needs the lane offset".into(),
                    ),
                    _ => {}
                }
                if let Some(l) = length_m {
                    c.within("maneuver.length_m", *l, 1.0, 1000.0);
                }
                if let Some(o) = offset_m {
                    c.within("maneuver.offset_m", *o, 0.05, 50.0);
                }
                c.within("maneuver.run_up_m", *run_up_m, 0.0, 1000.0);
                c.within("maneuver.run_out_m", *run_out_m, 0.0, 10_000.0);
            }
            Maneuver::Slalom {
                cone_spacing_m,
                cones,
                amplitude_m,
                run_up_m,
            } => {
                c.within("maneuver.cone_spacing_m", *cone_spacing_m, 0.2, 100.0);
                c.within("maneuver.cones", f64::from(*cones), 2.0, 200.0);
                c.within("maneuver.amplitude_m", *amplitude_m, 0.0, 20.0);
                c.within("maneuver.run_up_m", *run_up_m, 0.0, 1000.0);
            }
            Maneuver::JTurn {
                steering_wheel_deg,
                at_s,
                rate_deg_s,
            } => {
                c.within(
                    "maneuver.steering_wheel_deg",
                    *steering_wheel_deg,
                    -720.0,
                    720.0,
                );
                c.within("maneuver.at_s", *at_s, 0.0, self.duration_s);
                c.within("maneuver.rate_deg_s", *rate_deg_s, 1.0, 10_000.0);
            }
            Maneuver::Fishhook {
                steering_wheel_deg,
                at_s,
                rate_deg_s,
                dwell_s,
            } => {
                c.within(
                    "maneuver.steering_wheel_deg",
                    *steering_wheel_deg,
                    -720.0,
                    720.0,
                );
                c.within("maneuver.at_s", *at_s, 0.0, self.duration_s);
                c.within("maneuver.rate_deg_s", *rate_deg_s, 1.0, 10_000.0);
                c.within("maneuver.dwell_s", *dwell_s, 0.0, 60.0);
            }
            Maneuver::SineWithDwell {
                amplitude_deg,
                frequency_hz,
                dwell_s,
                at_s,
            } => {
                c.within("maneuver.amplitude_deg", *amplitude_deg, -720.0, 720.0);
                c.within("maneuver.frequency_hz", *frequency_hz, 0.01, 20.0);
                c.within("maneuver.dwell_s", *dwell_s, 0.0, 60.0);
                c.within("maneuver.at_s", *at_s, 0.0, self.duration_s);
            }
        }
        let d = &self.driver;
        match (d.speed_kmh, d.throttle) {
            (Some(v), None) => c.within("driver.speed_kmh", v, -20.0, 100.0),
            (None, Some(t)) => c.within("driver.throttle", t, 0.0, 1.0),
            (Some(_), Some(_)) => c.fail(
                "driver.throttle",
                "give driver.speed_kmh or driver.throttle, not both".into(),
            ),
            (None, None) => c.fail(
                "driver.speed_kmh",
                "missing: give driver.speed_kmh or driver.throttle".into(),
            ),
        }
        c.non_negative("driver.speed_kp_a_per_mps", d.speed_kp_a_per_mps);
        c.non_negative("driver.speed_ki_a_per_m", d.speed_ki_a_per_m);
        c.non_negative("driver.speed_kd_a_per_mps2", d.speed_kd_a_per_mps2);
        c.within("driver.speed_ramp_mps2", d.speed_ramp_mps2, 0.01, 20.0);
        c.within("driver.preview_time_s", d.preview_time_s, 0.01, 10.0);
        c.within("driver.preview_min_m", d.preview_min_m, 0.01, 100.0);
        c.within("driver.lane_use", d.lane_use, 0.0, 1.0);
        c.within("driver.update_hz", d.update_hz, 1.0, 100_000.0);
        c.finish()
    }
}
