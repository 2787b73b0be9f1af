//! Cone courses: the double lane changes and the slalom, their reference paths, and the test of
//! the vehicle's footprint against every cone.
//!
//! # The scaled ISO 3888-2 course
//!
//! ISO 3888-2 lays out five sections of 12, 13.5, 11, 12.5 and 12 m (61 m): an entry lane of
//! width 1.1·W + 0.25 m, a lane change, a side lane of width W + 1 m whose near edge lies 1 m
//! beyond the entry lane's, a lane change back, and an exit lane of 3 m (W is the vehicle's
//! width). The seed's course is 20.16 m long with a 1.8 m lateral displacement, which is not a
//! uniform scaling of the standard (61 m / 6 = 10.2 m). secv keeps the standard's proportions:
//! every section length is multiplied by `s = length_m / 61`, and so are the standard's fixed
//! margins (0.25 m, 1 m and 3 m) in the lane widths, while the vehicle's own width W enters at
//! full size — the margins are distances around the vehicle, which the scaling shrinks with
//! the course. The side lane's centre line lies `offset_m` from the entry lane's. For the SECV
//! (W = 0.59 m) this gives lanes of 0.732, 0.920 and 0.991 m.

use super::line;
use super::path::Path;
use crate::model::Params;
use secv_schemas::scenario::{DlcStandard, Maneuver, OffsetReading, SteeringMode};

/// Radius of a cone's base, m: a 0.35 m-based traffic cone at 1:6.
pub const CONE_RADIUS_M: f64 = 0.03;

/// A lane of the course: from `x0` to `x1` centred on `y`, `width` wide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lane {
    /// Start, m.
    pub x0_m: f64,
    /// End, m.
    pub x1_m: f64,
    /// Centre line, m.
    pub y_m: f64,
    /// Width between the cones' centres, m.
    pub width_m: f64,
}

/// A course of cones with the reference path the driver follows through it.
#[derive(Debug, Clone)]
pub struct Course {
    /// Cone positions (x, y), m.
    pub cones: Vec<[f64; 2]>,
    /// Lanes bounded by the cones (empty for a slalom).
    pub lanes: Vec<Lane>,
    /// The path the driver follows.
    pub path: Path,
    /// Arc length along the path at which the course is done, m.
    pub end_m: f64,
    /// The share of each lane's slack the driver's line uses: the scenario's `driver.lane_use`,
    /// or more where the vehicle's heading limit asks for it ([`DriverLine::max_heading_rad`]).
    pub lane_use: f64,
}

/// Sections and lane widths of a double lane change at full size.
struct DlcLayout {
    sections_m: [f64; 5],
    /// (factor on W, fixed margin in m, lower bound in m) for lanes 1, 3 and 5.
    widths: [(f64, f64, f64); 3],
    /// Centre-line displacement of lane 3, given the widths: `None` derives it from the
    /// near-edge gap.
    offset_m: Option<f64>,
    /// Gap between lane 1's and lane 3's near edges, m.
    edge_gap_m: f64,
}

fn layout(standard: DlcStandard) -> DlcLayout {
    match standard {
        DlcStandard::Iso3888_2 | DlcStandard::Iso3888_2Scaled => DlcLayout {
            sections_m: [12.0, 13.5, 11.0, 12.5, 12.0],
            widths: [(1.1, 0.25, 0.0), (1.0, 1.0, 0.0), (1.3, 0.25, 3.0)],
            offset_m: None,
            edge_gap_m: 1.0,
        },
        // NATO AVTP 03-160 itself was not at hand. Project Chrono's FED-alpha NATO double lane
        // change (demo_VEH_FEDA_DoubleLaneChange) lays out 15 / 28.6 / 25 / 28.6 / 15 m with
        // lanes of 2.8, 3.0 and 2.8 m for a 2.28 m wide vehicle and the side lane's near edge 1 m
        // beyond the entry lane's; the widths are those of 1.1·W + 0.25 and 1.2·W + 0.25 to
        // within 0.05 m, which is how secv sizes them for other vehicles.
        DlcStandard::NatoAvtp03_160 => DlcLayout {
            sections_m: [15.0, 28.6, 25.0, 28.6, 15.0],
            widths: [(1.1, 0.25, 0.0), (1.2, 0.25, 0.0), (1.1, 0.25, 0.0)],
            offset_m: None,
            edge_gap_m: 1.0,
        },
        DlcStandard::Iso3888_1 => DlcLayout {
            sections_m: [15.0, 30.0, 25.0, 25.0, 15.0],
            widths: [(1.1, 0.25, 0.0), (1.2, 0.25, 0.0), (1.3, 0.25, 0.0)],
            offset_m: Some(3.5),
            edge_gap_m: 0.0,
        },
    }
}

/// Spacing of the points of generated paths, m.
const PATH_STEP_M: f64 = 0.02;
/// Spacing of the knots the driver's line is solved on, m, and the most knots (a long course
/// gets a coarser spacing); the path interpolates between them.
const LINE_STEP_M: f64 = 0.05;
const LINE_KNOTS_MAX: usize = 1500;

/// The Catmull-Rom interpolant of `ys` (at unit spacing) at `t`.
fn catmull_rom(ys: &[f64], t: f64) -> f64 {
    let last = ys.len() - 1;
    let t = t.clamp(0.0, last as f64);
    let i = (t.floor() as usize).min(last - 1);
    let f = t - i as f64;
    let at = |k: isize| ys[(i as isize + k).clamp(0, last as isize) as usize];
    let (p0, p1, p2, p3) = (at(-1), at(0), at(1), at(2));
    p1 + 0.5
        * f
        * (p2 - p0 + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0)))
}

/// How the driver's line through a cone course uses the lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverLine {
    /// The share of each lane's slack the line may use, 0 to 1 (the scenario's
    /// `driver.lane_use`).
    pub lane_use: f64,
    /// How far before a lane's start and after its end the line keeps to the lane's band, m
    /// ([`DriverLine::new`]).
    pub hold_m: [f64; 2],
    /// The steepest the line may run off the course's axis, rad, when the vehicle travels in
    /// the direction its wheels point (crab steering: the actuators' limit, less a margin for
    /// the path follower's corrections); `None` for yawing modes.
    pub max_heading_rad: Option<f64>,
}

/// Share of the actuators' limit a crabbing line may use for its own heading; the rest is the
/// path follower's room to correct its offset (a 5 cm offset closed over a 0.6 m preview asks
/// for about 5°, a sixth of 30°).
const CRAB_HEADING_SHARE: f64 = 0.8;

impl DriverLine {
    /// The line of the scenario's `lane_use` for a vehicle steering in `mode`. How far it keeps
    /// to each lane beyond its ends: a crabbing body translates without yawing, so it is
    /// alongside a lane's cones from when its front reaches the lane until its rear leaves it,
    /// and its reference point (the mass centre) must keep the lane's band all that while. A
    /// yawing body turns with its line and is at the cones where its line is; its small swing
    /// about the line is what the slack's unused share is kept for.
    pub fn new(lane_use: f64, mode: SteeringMode, p: &Params) -> Self {
        let (front, length) = (p.body_front_x_m, p.body_size_m[0]);
        let crab = mode == SteeringMode::Crab;
        let hold_m = if crab {
            [front.max(0.0), (length - front).max(0.0)]
        } else {
            [0.0, 0.0]
        };
        let max_heading_rad = crab.then_some(CRAB_HEADING_SHARE * p.steering.max_wheel_angle_rad);
        DriverLine {
            lane_use,
            hold_m,
            max_heading_rad,
        }
    }
}

/// The double lane change a scenario's manoeuvre lays out for a vehicle `width_m` wide, or
/// `None` for another manoeuvre.
pub fn of_double_lane_change(m: &Maneuver, width_m: f64, line: DriverLine) -> Option<Course> {
    match m {
        Maneuver::DoubleLaneChange {
            standard,
            length_m,
            offset_m,
            offset_is,
            run_up_m,
            ..
        } => Some(double_lane_change(
            *standard, *length_m, *offset_m, *offset_is, *run_up_m, width_m, line,
        )),
        _ => None,
    }
}

impl Course {
    /// The course with `run_out_m` more of straight past its end, along its path's last
    /// heading, before the driver stops (nothing changes for 0).
    pub fn with_run_out(mut self, run_out_m: f64) -> Course {
        if run_out_m <= 0.0 {
            return self;
        }
        let pts = self.path.points();
        let (n, last) = (pts.len(), pts[pts.len() - 1]);
        let prev = pts[n.saturating_sub(2)];
        let (dx, dy) = (last[0] - prev[0], last[1] - prev[1]);
        let len = dx.hypot(dy).max(1e-9);
        let (ux, uy) = (dx / len, dy / len);
        let mut points = pts.to_vec();
        let steps = (run_out_m / RUN_OUT_STEP_M).ceil() as usize;
        for k in 1..=steps {
            let d = k as f64 * RUN_OUT_STEP_M;
            points.push([last[0] + ux * d, last[1] + uy * d]);
        }
        self.path = Path::new(points, false);
        self.end_m += run_out_m;
        self
    }
}

/// Spacing of a run-out's points, m.
const RUN_OUT_STEP_M: f64 = 0.05;

/// A double lane change starting `run_up_m` ahead of the origin, for a vehicle `width_m` wide.
/// `length_m` and `offset_m` stretch the layout (see the module notes); `None` keeps it.
/// `line` says how the driver's line uses the lanes.
pub fn double_lane_change(
    standard: DlcStandard,
    length_m: Option<f64>,
    offset_m: Option<f64>,
    offset_is: OffsetReading,
    run_up_m: f64,
    width_m: f64,
    line: DriverLine,
) -> Course {
    let DriverLine {
        lane_use,
        hold_m,
        max_heading_rad,
    } = line;
    let l = layout(standard);
    let full: f64 = l.sections_m.iter().sum();
    let s = length_m.map_or(1.0, |len| len / full);
    let width = |(k, margin, min): (f64, f64, f64)| (k * width_m + margin * s).max(min * s);
    let w = [width(l.widths[0]), width(l.widths[1]), width(l.widths[2])];
    let offset = match (offset_m, offset_is) {
        // The outer cone rows lie half a lane's width beyond each centre line (kept from
        // crossing: a span narrower than the two half-widths leaves the lanes side by side).
        (Some(span), OffsetReading::ConeSpan) => (span - 0.5 * (w[0] + w[1])).max(0.0),
        (Some(centre), OffsetReading::CentreLine) => centre,
        (None, _) => l
            .offset_m
            .map(|o| o * s)
            .unwrap_or(0.5 * w[0] + l.edge_gap_m * s + 0.5 * w[1]),
    };
    let mut x = run_up_m;
    let mut bounds = [0.0; 6];
    bounds[0] = x;
    for (i, sec) in l.sections_m.iter().enumerate() {
        x += sec * s;
        bounds[i + 1] = x;
    }
    let lanes = vec![
        Lane {
            x0_m: bounds[0],
            x1_m: bounds[1],
            y_m: 0.0,
            width_m: w[0],
        },
        Lane {
            x0_m: bounds[2],
            x1_m: bounds[3],
            y_m: offset,
            width_m: w[1],
        },
        Lane {
            x0_m: bounds[4],
            x1_m: bounds[5],
            y_m: 0.0,
            width_m: w[2],
        },
    ];
    let mut cones = Vec::new();
    for lane in &lanes {
        for x in [lane.x0_m, 0.5 * (lane.x0_m + lane.x1_m), lane.x1_m] {
            cones.push([x, lane.y_m + 0.5 * lane.width_m]);
            cones.push([x, lane.y_m - 0.5 * lane.width_m]);
        }
    }
    // The driver's line (see `line`): held at 0 up to the start, within each lane the share
    // `lane_use` of the lane's slack either side of its centre line (the slack being what the
    // vehicle's width and the cones' radius leave), free between the lanes, and in the exit
    // lane's bounds beyond it.
    let end_x = bounds[5] + 20.0;
    let centre_lines = |x: f64| {
        let blend = |x0: f64, x1: f64, y0: f64, y1: f64| {
            let t = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
            y0 + (y1 - y0) * t * t * t * (t * (6.0 * t - 15.0) + 10.0)
        };
        if x < bounds[2] {
            blend(bounds[1], bounds[2], 0.0, offset)
        } else {
            blend(bounds[3], bounds[4], offset, 0.0)
        }
    };
    let knots = (((end_x + 1.0) / LINE_STEP_M).ceil() as usize).clamp(64, LINE_KNOTS_MAX);
    let h = (end_x + 1.0) / knots as f64;
    let xs: Vec<f64> = (0..=knots).map(|i| -1.0 + i as f64 * h).collect();
    let solve = |lane_use: f64| {
        let band = |lane: &Lane| {
            let slack = (0.5 * (lane.width_m - width_m) - CONE_RADIUS_M).max(0.0);
            let room = lane_use.clamp(0.0, 1.0) * slack;
            (lane.y_m - room, lane.y_m + room)
        };
        let (lo, hi): (Vec<f64>, Vec<f64>) = xs
            .iter()
            .map(|&x| {
                if x <= 0.0 {
                    return (0.0, 0.0);
                }
                if x > bounds[5] {
                    return band(&lanes[2]);
                }
                // Within a lane's hold, in that lane's band (where two holds meet, in both).
                // A held stretch of knots acts one knot shorter at each end than it is (see
                // `line::HELD_EDGE_KNOTS`): each lane's band reaches one knot further.
                let edge = line::HELD_EDGE_KNOTS as f64 * h;
                let mut b = (f64::NEG_INFINITY, f64::INFINITY);
                for (k, l) in lanes.iter().enumerate() {
                    let from = if k == 0 {
                        0.0
                    } else {
                        l.x0_m - hold_m[0] - edge
                    };
                    if x >= from && x <= l.x1_m + hold_m[1] + edge {
                        let (lo, hi) = band(l);
                        b = (b.0.max(lo), b.1.min(hi));
                    }
                }
                if b.0 > b.1 {
                    let mid = 0.5 * (b.0 + b.1);
                    b = (mid, mid);
                }
                b
            })
            .unzip();
        match line::smoothest_within(&lo, &hi) {
            Ok(ys) => ys,
            Err(e) => {
                // Not seen on any layout; the lanes' centre lines joined by the quintic are the
                // line with no slack used, and the run goes on.
                tracing::warn!(
                    "double lane change: the driver's line: {e}; it holds the centre lines"
                );
                xs.iter().map(|&x| centre_lines(x)).collect()
            }
        }
    };
    let steepest = |ys: &[f64]| {
        ys.windows(2)
            .map(|w| ((w[1] - w[0]) / h).atan().abs())
            .fold(0.0, f64::max)
    };
    let mut ys = solve(lane_use);
    let mut used = lane_use;
    // A vehicle that travels where its wheels point (crab) cannot take a line steeper than its
    // actuators: it uses more of the lanes' slack, the least more that brings the line within
    // them (bisection on the share; the line flattens as the share grows). Where even the whole
    // slack is too little, it takes the whole slack and the report says so.
    if let Some(limit) = max_heading_rad
        && steepest(&ys) > limit
    {
        let full = solve(1.0);
        used = 1.0;
        if steepest(&full) > limit {
            ys = full;
        } else {
            let (mut lo_use, mut hi_use, mut best) = (lane_use, 1.0, full);
            for _ in 0..12 {
                let mid = 0.5 * (lo_use + hi_use);
                let y = solve(mid);
                if steepest(&y) > limit {
                    lo_use = mid;
                } else {
                    hi_use = mid;
                    best = y;
                }
            }
            ys = best;
            used = hi_use;
        }
    }
    let n = ((end_x + 1.0) / PATH_STEP_M).ceil() as usize;
    let pts = (0..=n)
        .map(|i| -1.0 + i as f64 * PATH_STEP_M)
        .map(|x| [x, catmull_rom(&ys, (x + 1.0) / h)])
        .collect();
    let path = Path::new(pts, false);
    // Arc length is a little longer than x across the lane changes; finish once past the exit.
    let (_, end_m) = path.nearest([bounds[5] + 1.0, 0.0], None, 0);
    Course {
        cones,
        lanes,
        path,
        end_m,
        lane_use: used,
    }
}

/// A slalom: `cones` cones on the x axis every `spacing_m` from `run_up_m` on, and a sine path
/// of amplitude `amplitude_m` that passes the first cone on its left.
pub fn slalom(spacing_m: f64, cones: u32, amplitude_m: f64, run_up_m: f64) -> Course {
    let x0 = run_up_m;
    let cone_list: Vec<[f64; 2]> = (0..cones)
        .map(|i| [x0 + f64::from(i) * spacing_m, 0.0])
        .collect();
    let start = x0 - 0.5 * spacing_m;
    let stop = x0 + (f64::from(cones) - 0.5) * spacing_m;
    let end_x = stop + 20.0;
    let n = ((end_x + 1.0) / PATH_STEP_M).ceil() as usize;
    let y = |x: f64| {
        if x <= start || x >= stop {
            0.0
        } else {
            amplitude_m * (std::f64::consts::PI * (x - start) / spacing_m).sin()
        }
    };
    let path = Path::new(
        (0..=n)
            .map(|i| -1.0 + i as f64 * PATH_STEP_M)
            .map(|x| [x, y(x)])
            .collect(),
        false,
    );
    let (_, end_m) = path.nearest([stop + 1.0, 0.0], None, 0);
    Course {
        cones: cone_list,
        lanes: Vec::new(),
        path,
        end_m,
        lane_use: 0.0,
    }
}

/// Whether a body footprint (a rectangle `length_m` × `width_m` whose front is `front_x_m` ahead
/// of the pose's point) at pose (`x`, `y`, `yaw`) touches a cone's base at `cone`.
pub fn footprint_hits(
    pose: [f64; 3],
    front_x_m: f64,
    length_m: f64,
    width_m: f64,
    cone: [f64; 2],
) -> bool {
    let (s, c) = pose[2].sin_cos();
    footprint_hits_turned(pose, s, c, front_x_m, length_m, width_m, cone)
}

/// How far a point of a footprint (see [`footprint_hits`]) can lie from the pose's point, and a
/// cone's base beyond it still touch: a cone farther away than this cannot be hit.
pub fn footprint_reach_m(front_x_m: f64, length_m: f64, width_m: f64) -> f64 {
    // (A millionth more: the test that skips a cone must never skip one that touches.)
    (front_x_m
        .abs()
        .max((length_m - front_x_m).abs())
        .hypot(0.5 * width_m)
        + CONE_RADIUS_M)
        * (1.0 + 1e-6)
}

/// [`footprint_hits`] with the pose's yaw already as its sine and cosine.
pub fn footprint_hits_turned(
    pose: [f64; 3],
    s: f64,
    c: f64,
    front_x_m: f64,
    length_m: f64,
    width_m: f64,
    cone: [f64; 2],
) -> bool {
    let dx = cone[0] - pose[0];
    let dy = cone[1] - pose[1];
    let lx = c * dx + s * dy;
    let ly = -s * dx + c * dy;
    let ex = if lx > front_x_m {
        lx - front_x_m
    } else if lx < front_x_m - length_m {
        front_x_m - length_m - lx
    } else {
        0.0
    };
    let hw = 0.5 * width_m;
    let ey = (ly.abs() - hw).max(0.0);
    ex * ex + ey * ey <= CONE_RADIUS_M * CONE_RADIUS_M
}
