//! The ground under the wheels: a height field over the world's (x, y) and the friction
//! coefficient at each point, as data the step queries without allocating.
//!
//! The height is the sum of a tilted plane (grade along x, cross slope along y), analytic
//! features placed on the course (bumps, steps, ramps, potholes, across the width or on one
//! side), a sampled height map (bilinear between samples) and a random road profile (two
//! tracks, left and right). The friction coefficient is the road's, or the last patch's that
//! contains the point. A ground with none of these is the flat plane, and the step takes its
//! flat path (the same bits as a model without ground).
//!
//! Each query returns the height, its gradient and the friction: the step makes the tire's
//! normal the surface's normal there (a point contact: a wheel meets an edge shorter than its
//! contact patch all at once; see [`Feature::Step`]).

use crate::WHEELS;

/// One value per wheel.
type Lanes = [f64; WHEELS];

/// The ground under eight points (see [`Ground::at_lanes`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundLanes {
    /// Heights above the plane, m.
    pub height_m: Lanes,
    /// dh/dx and dh/dy of the plane's frame.
    pub gradient: [Lanes; 2],
    /// Friction coefficients.
    pub mu: Lanes,
}

/// What the fast step keeps of the ground under each wheel from one step to the next (its
/// vehicle's, one for each ground it is put on): the friction each wheel had with the box about
/// it in which no patch has an edge (inside that box every patch holds the wheel or none does,
/// so its friction is the same), and the constants of the ground's height map.
///
/// A wheel moves 0.6 mm a tick at 2 km/h (4.4 mm at 16 km/h) and stays many ticks in a friction
/// box; while it does, the step reads what it kept instead of testing every patch. What it keeps
/// is what the query would find, so the answer is the same bits with or without it. (The map's
/// samples are read at every call: see `HeightMap::read_corners`.) [`GroundMemo::follow`]
/// makes a memo a ground's (it knows the ground by its address); the vehicle does so once, when
/// it is put on the ground, and the step then trusts it.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundMemo {
    /// The ground it was filled for (its address), 0 for none.
    ground: usize,
    /// Each wheel's friction box, open: x from, x to, y from, y to.
    patch_box: [Lanes; 4],
    /// The friction found in it.
    mu: Lanes,
    /// The road's friction it was found with (a patch-free point has it).
    road_mu: f64,
    /// The height map's constants.
    map: MapConstants,
    /// The ground's [`Ground::gravity_unit`].
    down: [f64; 3],
}

impl GroundMemo {
    /// Makes the memo one of `ground`'s: emptied and its constants worked out if it was
    /// another's (or none's).
    #[inline(always)]
    pub fn follow(&mut self, ground: &Ground) {
        let me = ground as *const Ground as usize;
        if self.ground != me {
            *self = GroundMemo {
                ground: me,
                map: ground
                    .heightmap
                    .as_ref()
                    .map(MapConstants::of)
                    .unwrap_or_default(),
                down: ground.gravity_unit(),
                ..GroundMemo::default()
            };
        }
    }

    /// The ground's [`Ground::gravity_unit`] (of the ground it follows).
    #[inline(always)]
    pub fn gravity_unit(&self) -> [f64; 3] {
        self.down
    }
}

/// What a height map's query computes from its size alone.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct MapConstants {
    /// Whether the map has at least 2 × 2 samples (else it is level at its first).
    sampled: bool,
    /// The cell's inverse, 1/m.
    inv: f64,
    /// The last sample's place along x and y.
    max: [f64; 2],
    /// The last cell's first sample's place along x and y.
    last: [f64; 2],
    /// Samples per row.
    row: f64,
}

impl MapConstants {
    fn of(m: &HeightMap) -> Self {
        let (nx, ny) = (m.nx, m.ny);
        let sampled =
            nx >= 2 && ny >= 2 && nx.checked_mul(ny).is_some_and(|n| m.heights_m.len() >= n);
        if !sampled {
            return MapConstants::default();
        }
        MapConstants {
            sampled,
            inv: 1.0 / m.cell_m,
            max: [(nx - 1) as f64, (ny - 1) as f64],
            last: [(nx - 2) as f64, (ny - 2) as f64],
            row: nx as f64,
        }
    }
}

impl Default for GroundMemo {
    fn default() -> Self {
        GroundMemo {
            ground: 0,
            // Empty boxes, which hold no point.
            patch_box: [
                [f64::INFINITY; WHEELS],
                [f64::NEG_INFINITY; WHEELS],
                [f64::INFINITY; WHEELS],
                [f64::NEG_INFINITY; WHEELS],
            ],
            mu: [0.0; WHEELS],
            road_mu: f64::NAN,
            map: MapConstants::default(),
            down: [0.0, 0.0, -1.0],
        }
    }
}

/// What the ground is at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Height above the world's datum, m.
    pub height_m: f64,
    /// dh/dx and dh/dy in world axes.
    pub gradient: [f64; 2],
    /// Friction coefficient.
    pub mu: f64,
}

/// Where across the course a feature lies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Its least world y, m.
    pub y_min_m: f64,
    /// Its greatest world y, m.
    pub y_max_m: f64,
}

impl Span {
    /// Across the whole width.
    pub const ALL: Span = Span {
        y_min_m: f64::NEG_INFINITY,
        y_max_m: f64::INFINITY,
    };

    fn holds(&self, y: f64) -> bool {
        y >= self.y_min_m && y <= self.y_max_m
    }
}

/// An analytic feature of the course, each a function of x alone within its span of y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feature {
    /// A cosine bump from `x_m` over `length_m`, `height_m` at its middle (negative: a dip).
    Bump {
        /// Start, m.
        x_m: f64,
        /// Length, m.
        length_m: f64,
        /// Height at the middle, m.
        height_m: f64,
        /// Where across.
        span: Span,
    },
    /// A step of `height_m` (negative: down) at `x_m`, its edge rounded over `rounding_m`
    /// (a half-cosine from `x_m − rounding_m/2` to `x_m + rounding_m/2`).
    ///
    /// With a `wheel_radius_m` above zero the step is the one a rigid wheel of that radius
    /// meets: the path of its lowest point as it rolls over the edge, which is the circle
    /// about the edge's corner (the enveloping profile of a rigid ring). A point contact would
    /// meet the step's face itself and see a wall; the wheel meets the corner at the angle
    /// `acos(1 − h/r)` (32° for a step of 15 % of the radius). The tire's own compliance is
    /// then the point's, on that profile.
    Step {
        /// Where the edge is, m.
        x_m: f64,
        /// Rise (negative: drop), m.
        height_m: f64,
        /// Length over which the edge is rounded, m (without a wheel radius).
        rounding_m: f64,
        /// The wheel's radius the profile envelops, m (0: the rounded step itself).
        wheel_radius_m: f64,
        /// Where across.
        span: Span,
    },
    /// A trench from `x_m`, `width_m` wide and `depth_m` deep, met by a rigid wheel of
    /// `wheel_radius_m`: the wheel's lowest point is held up by whichever of the near edge's
    /// corner, the far edge's corner and the trench's floor holds it highest, so a trench
    /// narrower than the wheel is bridged part way down (a wheel of radius r over a gap w sinks
    /// r − sqrt(r² − w²/4) at most), and a wide one is two steps.
    Trench {
        /// Near edge, m.
        x_m: f64,
        /// Width, m.
        width_m: f64,
        /// Depth, m (positive).
        depth_m: f64,
        /// The wheel's radius, m (0: the trench's own walls).
        wheel_radius_m: f64,
        /// Where across.
        span: Span,
    },
    /// A straight ramp rising `height_m` from `x_m` over `length_m`, then level at its top.
    Ramp {
        /// Foot, m.
        x_m: f64,
        /// Length, m.
        length_m: f64,
        /// Rise, m.
        height_m: f64,
        /// Where across.
        span: Span,
    },
}

impl Feature {
    /// Height and dh/dx at `x`, or nothing outside its span.
    fn at(&self, x: f64, y: f64) -> (f64, f64) {
        use std::f64::consts::PI;
        match *self {
            Feature::Bump {
                x_m,
                length_m,
                height_m,
                span,
            } => {
                let t = (x - x_m) / length_m;
                if !span.holds(y) || !(0.0..=1.0).contains(&t) {
                    return (0.0, 0.0);
                }
                let (s, c) = (2.0 * PI * t).sin_cos();
                (0.5 * height_m * (1.0 - c), PI * height_m * s / length_m)
            }
            Feature::Step {
                x_m,
                height_m,
                rounding_m,
                wheel_radius_m: r,
                span,
            } => {
                if !span.holds(y) {
                    return (0.0, 0.0);
                }
                if r > 0.0 {
                    // The lowest point of a wheel whose circle touches the corner: before an
                    // edge up (u = x_m − x), after an edge down (u = x − x_m).
                    let (u, up) = if height_m >= 0.0 {
                        (x_m - x, true)
                    } else {
                        (x - x_m, false)
                    };
                    let top = if up { height_m } else { 0.0 };
                    let bottom = if up { 0.0 } else { height_m };
                    if u <= 0.0 {
                        // On the upper level.
                        return (top, 0.0);
                    }
                    if u >= r {
                        return (bottom, 0.0);
                    }
                    let root = (r * r - u * u).sqrt();
                    let h = top - (r - root);
                    if h <= bottom {
                        return (bottom, 0.0);
                    }
                    // dh/du = −u/root; du/dx = −1 up, +1 down.
                    let slope = u / root;
                    return (h, if up { slope } else { -slope });
                }
                let t = (x - (x_m - 0.5 * rounding_m)) / rounding_m;
                if t <= 0.0 {
                    (0.0, 0.0)
                } else if t >= 1.0 {
                    (height_m, 0.0)
                } else {
                    let (s, c) = (PI * t).sin_cos();
                    (
                        0.5 * height_m * (1.0 - c),
                        0.5 * PI * height_m * s / rounding_m,
                    )
                }
            }
            Feature::Trench {
                x_m,
                width_m,
                depth_m,
                wheel_radius_m: r,
                span,
            } => {
                let far = x_m + width_m;
                if !span.holds(y) || x <= x_m || x >= far {
                    return (0.0, 0.0);
                }
                // Support by a corner at horizontal distance u: the circle's bottom lies
                // r − sqrt(r² − u²) below the corner, beyond r the corner cannot hold it.
                let corner = |u: f64| {
                    if u < r {
                        let root = (r * r - u * u).sqrt();
                        (-(r - root), u / root)
                    } else {
                        (f64::NEG_INFINITY, 0.0)
                    }
                };
                let (near, near_slope) = corner(x - x_m);
                let (far_h, far_slope) = corner(far - x);
                let mut best = (-depth_m, 0.0);
                if near > best.0 {
                    // Falling away from the near corner: dh/dx = −u/root.
                    best = (near, -near_slope);
                }
                if far_h > best.0 {
                    best = (far_h, far_slope);
                }
                best
            }
            Feature::Ramp {
                x_m,
                length_m,
                height_m,
                span,
            } => {
                if !span.holds(y) || x <= x_m {
                    (0.0, 0.0)
                } else if x >= x_m + length_m {
                    (height_m, 0.0)
                } else {
                    (height_m * (x - x_m) / length_m, height_m / length_m)
                }
            }
        }
    }
}

/// Heights sampled on a regular grid, bilinear between samples and clamped to the edge samples
/// outside the grid. Bilinear, not bicubic: it never overshoots the samples (a step in the map
/// stays a step, without the ringing a cubic adds beside it), its height is continuous, and it
/// costs four reads; its gradient jumps at cell edges, which the tire's own compliance smooths.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightMap {
    /// World (x, y) of sample (0, 0), m.
    pub origin_m: [f64; 2],
    /// Distance between samples along x and y, m.
    pub cell_m: f64,
    /// Samples along x.
    pub nx: usize,
    /// Samples along y.
    pub ny: usize,
    /// Heights, m, row by row: `heights[j * nx + i]` is at `origin + (i, j)·cell`.
    pub heights_m: Vec<f64>,
}

impl HeightMap {
    /// Adds the map's height and gradient at eight points to `out`: [`HeightMap::at_checked`]'s
    /// arithmetic in the same order (so the same bits), laid out as three passes over the
    /// eight points, the cells' places and weights and the gradients' selections in vectors
    /// and the four samples of each point's cell read as two pairs (`read_corners`). `memo`
    /// holds the map's constants.
    #[inline(always)]
    fn add_lanes<const AVX2: bool>(
        &self,
        x: &Lanes,
        y: &Lanes,
        memo: &GroundMemo,
        out: &mut GroundLanes,
    ) {
        let c = memo.map;
        if !c.sampled {
            let h = self.heights_m.first().copied().unwrap_or(0.0);
            for w in 0..WHEELS {
                out.height_m[w] += h;
            }
            return;
        }
        // The highest first sample a cell can have with both its rows inside the map: every
        // cell is clamped to it, so that the samples are read without a check per point (a
        // map's own cells are below it; this holds whatever the memo says).
        let Some(top) = (self.nx.checked_add(2)).and_then(|n| self.heights_m.len().checked_sub(n))
        else {
            return;
        };
        let top = top as f64;
        let inv = c.inv;
        let ([max_x, max_y], [last_i, last_j], row) = (c.max, c.last, c.row);
        // Each point's place in the grid, its cell (the index of its first sample, a whole
        // number held exactly in an f64) and its place in the cell.
        let (mut cell, mut tx, mut ty): (Lanes, Lanes, Lanes) =
            ([0.0; WHEELS], [0.0; WHEELS], [0.0; WHEELS]);
        let (mut fx, mut fy): (Lanes, Lanes) = ([0.0; WHEELS], [0.0; WHEELS]);
        for w in 0..WHEELS {
            fx[w] = (x[w] - self.origin_m[0]) * inv;
            fy[w] = (y[w] - self.origin_m[1]) * inv;
            let (cx, cy) = (fx[w].clamp(0.0, max_x), fy[w].clamp(0.0, max_y));
            // `lanes::min` is `f64::min` here: a NaN place's floor gives the last cell in both.
            let i = crate::lanes::min(cx.floor(), last_i);
            let j = crate::lanes::min(cy.floor(), last_j);
            (tx[w], ty[w]) = (cx - i, cy - j);
            cell[w] = crate::lanes::min(crate::lanes::max(j * row + i, 0.0), top);
        }
        let mut corner: [Lanes; 4] = [[0.0; WHEELS]; 4];
        self.read_corners::<AVX2>(&cell, &mut corner);
        for w in 0..WHEELS {
            let (h00, h10, h01, h11) = (corner[0][w], corner[1][w], corner[2][w], corner[3][w]);
            let h0 = h00 + (h10 - h00) * tx[w];
            let h1 = h01 + (h11 - h01) * tx[w];
            let h = h0 + (h1 - h0) * ty[w];
            let dx = ((h10 - h00) * (1.0 - ty[w]) + (h11 - h01) * ty[w]) * inv;
            let dy = (h1 - h0) * inv;
            // Outside the grid the clamped height is level.
            let in_x = (fx[w] > 0.0) & (fx[w] < max_x);
            let in_y = (fy[w] > 0.0) & (fy[w] < max_y);
            out.height_m[w] += h;
            out.gradient[0][w] += if in_x { dx } else { 0.0 };
            out.gradient[1][w] += if in_y { dy } else { 0.0 };
        }
    }

    /// Reads the four samples of each point's cell, (i, j), (i + 1, j), (i, j + 1) and
    /// (i + 1, j + 1), into lanes of `corner[0..4]`, `cell` each cell's first sample: a whole
    /// number from 0 to the map's size less a row and two samples (as [`HeightMap::add_lanes`]
    /// clamps it).
    ///
    /// At every call, each cell's two pairs of samples two 128-bit reads, put into lanes in
    /// registers in the step compiled for AVX2. The memo once kept the samples while every wheel
    /// stayed in its cell and read all eight again, a lane at a time, when one left (at 86 % of
    /// the sub-steps at 16 km/h on the ground bench's 2 cm cells); this is the same values, so
    /// the same bits, and on a Zen 3 EPYC the bench's map with patches at 16 km/h took 343 ns a
    /// step against the memo's 366 (medians of eight runs), near the same query on a map of 1 m
    /// cells that stays in the first-level cache (326).
    #[inline(always)]
    fn read_corners<const AVX2: bool>(&self, cell: &Lanes, corner: &mut [Lanes; 4]) {
        let nx = self.nx;
        let base = self.heights_m.as_ptr();
        let mut k: [usize; WHEELS] = [0; WHEELS];
        for w in 0..WHEELS {
            // A whole number at most the map's length less nx + 2; `whole_to_index` keeps its
            // low 32 bits, which can only make it smaller.
            k[w] = crate::lanes::whole_to_index(cell[w]);
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            use std::arch::x86_64::*;
            for half in 0..2 {
                // SAFETY: every k is at most the map's length less nx + 2 (see above), so the
                // samples k, k + 1, k + nx and k + nx + 1 are inside it; the vector operations
                // are AVX's, and `AVX2` is set only in the step compiled for AVX2, which runs
                // only on a CPU that has it (`StepIsa::detect`).
                unsafe {
                    let pair = |w: usize, row: usize| _mm_loadu_pd(base.add(k[4 * half + w] + row));
                    for r in 0..2 {
                        let (a, b) = (pair(0, r * nx), pair(1, r * nx));
                        let (c, d) = (pair(2, r * nx), pair(3, r * nx));
                        // (a0, a1, c0, c1) and (b0, b1, d0, d1): their low halves interleaved
                        // are the four cells' first samples in the row, the high the second.
                        let ac = _mm256_insertf128_pd(_mm256_castpd128_pd256(a), c, 1);
                        let bd = _mm256_insertf128_pd(_mm256_castpd128_pd256(b), d, 1);
                        let lanes = corner.as_mut_ptr();
                        let at = |c: usize| (*lanes.add(2 * r + c)).as_mut_ptr().add(4 * half);
                        _mm256_storeu_pd(at(0), _mm256_unpacklo_pd(ac, bd));
                        _mm256_storeu_pd(at(1), _mm256_unpackhi_pd(ac, bd));
                    }
                }
            }
            return;
        }
        for w in 0..WHEELS {
            // SAFETY: as above, the four samples are inside the map.
            unsafe {
                let at = |d: usize| *base.add(k[w] + d);
                (corner[0][w], corner[1][w]) = (at(0), at(1));
                (corner[2][w], corner[3][w]) = (at(nx), at(nx + 1));
            }
        }
    }

    /// Height and gradient at one point, `inv` the cell's inverse. A map of fewer than 2 × 2
    /// samples is level at its one sample (or 0 with none).
    #[inline(always)]
    fn at_inv(&self, x: f64, y: f64, inv: f64) -> (f64, [f64; 2]) {
        let (nx, ny) = (self.nx, self.ny);
        if nx < 2 || ny < 2 || self.heights_m.len() < nx * ny {
            return (self.heights_m.first().copied().unwrap_or(0.0), [0.0, 0.0]);
        }
        self.at_checked(x, y, inv)
    }

    /// Height and gradient at (x, y) of a map of at least 2 × 2 samples, `inv` the cell's
    /// inverse.
    #[inline(always)]
    fn at_checked(&self, x: f64, y: f64, inv: f64) -> (f64, [f64; 2]) {
        let (nx, ny) = (self.nx, self.ny);
        let (max_x, max_y) = ((nx - 1) as f64, (ny - 1) as f64);
        let fx = (x - self.origin_m[0]) * inv;
        let fy = (y - self.origin_m[1]) * inv;
        let (cx, cy) = (fx.clamp(0.0, max_x), fy.clamp(0.0, max_y));
        // Truncation is the floor of a number at or above 0.
        let i = (cx as usize).min(nx - 2);
        let j = (cy as usize).min(ny - 2);
        let (tx, ty) = (cx - i as f64, cy - j as f64);
        let k = j * nx + i;
        let row0 = &self.heights_m[k..k + 2];
        let row1 = &self.heights_m[k + nx..k + nx + 2];
        let (h00, h10, h01, h11) = (row0[0], row0[1], row1[0], row1[1]);
        let h0 = h00 + (h10 - h00) * tx;
        let h1 = h01 + (h11 - h01) * tx;
        let h = h0 + (h1 - h0) * ty;
        // Outside the grid the clamped height is level.
        let dx = if fx > 0.0 && fx < max_x {
            ((h10 - h00) * (1.0 - ty) + (h11 - h01) * ty) * inv
        } else {
            0.0
        };
        let dy = if fy > 0.0 && fy < max_y {
            (h1 - h0) * inv
        } else {
            0.0
        };
        (h, [dx, dy])
    }
}

/// A random road's two tracks, sampled along x: the left track's profile applies at y ≥ 0 of
/// the course's centre line and the right's below, blended linearly across `blend_m` about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracks {
    /// World x of the first sample, m.
    pub x0_m: f64,
    /// Distance between samples, m.
    pub dx_m: f64,
    /// Heights of the left track, m.
    pub left_m: Vec<f64>,
    /// Heights of the right track, m.
    pub right_m: Vec<f64>,
    /// Width over which the two tracks blend, m, about y = 0.
    pub blend_m: f64,
}

impl Tracks {
    fn profile(v: &[f64], x0: f64, dx: f64, x: f64) -> (f64, f64) {
        let n = v.len();
        if n < 2 {
            return (v.first().copied().unwrap_or(0.0), 0.0);
        }
        let f = (x - x0) / dx;
        if f <= 0.0 || f >= (n - 1) as f64 {
            return (if f <= 0.0 { v[0] } else { v[n - 1] }, 0.0);
        }
        let i = f.floor() as usize;
        let t = f - i as f64;
        (v[i] + (v[i + 1] - v[i]) * t, (v[i + 1] - v[i]) / dx)
    }

    fn at(&self, x: f64, y: f64) -> (f64, [f64; 2]) {
        let (hl, gl) = Self::profile(&self.left_m, self.x0_m, self.dx_m, x);
        let (hr, gr) = Self::profile(&self.right_m, self.x0_m, self.dx_m, x);
        let w = (0.5 + y / self.blend_m.max(1e-9)).clamp(0.0, 1.0);
        let inside = y.abs() < 0.5 * self.blend_m;
        let dw = if inside { 1.0 / self.blend_m } else { 0.0 };
        (hr + (hl - hr) * w, [gr + (gl - gr) * w, (hl - hr) * dw])
    }
}

/// A box of friction, m, world axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patch {
    /// x from, m.
    pub x_min_m: f64,
    /// x to, m.
    pub x_max_m: f64,
    /// y from, m.
    pub y_min_m: f64,
    /// y to, m.
    pub y_max_m: f64,
    /// Its friction coefficient.
    pub mu: f64,
}

impl Patch {
    /// Whether (x, y) lies in the box (a selection, not a branch, so that a pass over eight
    /// points vectorises).
    #[inline(always)]
    fn holds(&self, x: f64, y: f64) -> bool {
        (x >= self.x_min_m) & (x <= self.x_max_m) & (y >= self.y_min_m) & (y <= self.y_max_m)
    }
}

impl Patch {
    /// The open box about (x, y) in which none of `patches` has an edge, as x from, x to, y
    /// from, y to (empty if the point lies on an edge, or is not a number).
    fn free_box(patches: &[Patch], x: f64, y: f64) -> [f64; 4] {
        let mut b = [
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
        ];
        let mut narrow = |lo: usize, at: f64, edge: f64| {
            if edge < at {
                b[lo] = b[lo].max(edge);
            } else if edge > at {
                b[lo + 1] = b[lo + 1].min(edge);
            } else {
                // On the edge (or not a number): a box that holds nothing.
                (b[lo], b[lo + 1]) = (f64::INFINITY, f64::NEG_INFINITY);
            }
        };
        for p in patches {
            narrow(0, x, p.x_min_m);
            narrow(0, x, p.x_max_m);
            narrow(2, y, p.y_min_m);
            narrow(2, y, p.y_max_m);
        }
        b
    }
}

/// The whole ground.
///
/// Its base plane is the frame the vehicle moves in: the model's x and y run along the plane
/// (x up the grade) and its z along the plane's normal, and the plane's tilt enters as gravity's
/// ([`Ground::gravity_unit`]), which is exact for a plane of any slope. The features, the map
/// and the road profile are heights above that plane, met by each wheel along the local
/// normal: exact for the tire's forces, while the body's load transfer on a feature's own
/// slope is that of the plane it sits on (a point of the reports' limits).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Ground {
    /// dh/dx and dh/dy of the base plane in the world (a grade of 30 % is 0.3).
    pub slope: [f64; 2],
    /// Features, summed.
    pub features: Vec<Feature>,
    /// A height map, added.
    pub heightmap: Option<HeightMap>,
    /// A random road profile, added.
    pub tracks: Option<Tracks>,
    /// Friction patches; the last that holds a point gives its friction.
    pub patches: Vec<Patch>,
}

impl Ground {
    /// The flat plane.
    pub fn flat() -> Self {
        Ground::default()
    }

    /// Whether it is the flat plane of the road's friction everywhere (the step's flat path).
    pub fn is_flat(&self) -> bool {
        self.slope == [0.0, 0.0]
            && self.features.is_empty()
            && self.heightmap.is_none()
            && self.tracks.is_none()
            && self.patches.is_empty()
    }

    /// Whether it has heights above its plane (features, a map or a road profile): without,
    /// every wheel meets the plane itself and the step keeps its flat path for the contact.
    pub fn has_heights(&self) -> bool {
        !self.features.is_empty() || self.heightmap.is_some() || self.tracks.is_some()
    }

    /// Gravity's direction in the plane's frame (x along the plane's grade, z its normal): a
    /// unit vector, (0, 0, −1) on a level plane.
    pub fn gravity_unit(&self) -> [f64; 3] {
        let [a, b] = self.slope;
        let lx = (1.0 + a * a).sqrt();
        let ln = (1.0 + a * a + b * b).sqrt();
        [-a / lx, -b / (ln * lx), -1.0 / ln]
    }

    /// The ground at (x, y) of the plane's frame, its height above the plane, with `mu` where
    /// no patch holds it.
    pub fn at(&self, x: f64, y: f64, mu: f64) -> Contact {
        let (mut h, mut g, mut m) = (0.0, [0.0, 0.0], mu);
        for f in &self.features {
            let (fh, fg) = f.at(x, y);
            h += fh;
            g[0] += fg;
        }
        let mut add = |(ph, pg): (f64, [f64; 2])| {
            h += ph;
            g[0] += pg[0];
            g[1] += pg[1];
        };
        if let Some(map) = &self.heightmap {
            add(map.at_inv(x, y, 1.0 / map.cell_m));
        }
        if let Some(t) = &self.tracks {
            add(t.at(x, y));
        }
        for p in &self.patches {
            if p.holds(x, y) {
                m = p.mu;
            }
        }
        Contact {
            height_m: h,
            gradient: g,
            mu: m,
        }
    }

    /// The ground under eight points at once, as [`Ground::at`] gives it point by point (the
    /// same pieces in the same order, so the same bits), laid out for the fast step: each
    /// piece of the ground is one pass over the eight points, and the patches' tests are
    /// selections rather than branches, which the compiler vectorises.
    pub fn at_lanes(&self, x: &Lanes, y: &Lanes, mu: f64, out: &mut GroundLanes) {
        let mut memo = GroundMemo::default();
        memo.follow(self);
        self.at_lanes_kept::<false>(x, y, mu, &mut memo, out);
    }

    /// [`Ground::at_lanes`] for points that move a little from one call to the next, the
    /// wheels of one vehicle from tick to tick: what `memo` kept of the last call's friction
    /// boxes is read instead of the patches while each point stays in its box (the same bits,
    /// see [`GroundMemo`]). Inlined, so that it is compiled for the instruction set of the step
    /// that calls it; `AVX2` only in a step compiled for AVX2 (the map's samples are then read
    /// as vectors, the same values).
    ///
    /// The memo must be this ground's (one [`GroundMemo::follow`] has made so): the step's
    /// vehicle makes it so once, when it is put on the ground. (With another ground's memo the
    /// answers would be wrong; never a read outside the map, whose bounds are this ground's.)
    #[inline(always)]
    pub(crate) fn at_lanes_kept<const AVX2: bool>(
        &self,
        x: &Lanes,
        y: &Lanes,
        mu: f64,
        memo: &mut GroundMemo,
        out: &mut GroundLanes,
    ) {
        debug_assert_eq!(memo.ground, self as *const Ground as usize);
        out.height_m = [0.0; WHEELS];
        out.gradient = [[0.0; WHEELS]; 2];
        for f in &self.features {
            for w in 0..WHEELS {
                let (fh, fg) = f.at(x[w], y[w]);
                out.height_m[w] += fh;
                out.gradient[0][w] += fg;
            }
        }
        if let Some(m) = &self.heightmap {
            m.add_lanes::<AVX2>(x, y, memo, out);
        }
        if let Some(t) = &self.tracks {
            for w in 0..WHEELS {
                let (th, tg) = t.at(x[w], y[w]);
                out.height_m[w] += th;
                out.gradient[0][w] += tg[0];
                out.gradient[1][w] += tg[1];
            }
        }
        self.friction_lanes_kept(x, y, mu, memo, &mut out.mu);
    }

    /// The friction of [`Ground::at_lanes_kept`] alone, for a ground without heights.
    #[inline(always)]
    pub(crate) fn friction_lanes_kept(
        &self,
        x: &Lanes,
        y: &Lanes,
        mu: f64,
        memo: &mut GroundMemo,
        out: &mut Lanes,
    ) {
        if self.patches.is_empty() {
            *out = [mu; WHEELS];
            return;
        }
        // Whether every point is still inside its friction box.
        let b = &memo.patch_box;
        // (The points outside as the bits of a word, which the compiler takes from the
        // comparisons' signs at once.)
        let mut outside = 0_u32;
        for w in 0..WHEELS {
            let inside = (x[w] > b[0][w]) & (x[w] < b[1][w]) & (y[w] > b[2][w]) & (y[w] < b[3][w]);
            outside |= u32::from(!inside) << w;
        }
        if outside != 0 || memo.road_mu != mu {
            self.refill_friction(x, y, mu, memo);
        }
        *out = memo.mu;
    }

    /// Finds each point's friction and its box again (when a wheel has crossed a patch's
    /// edge; in line, as [`HeightMap::refill`]).
    #[inline(always)]
    fn refill_friction(&self, x: &Lanes, y: &Lanes, mu: f64, memo: &mut GroundMemo) {
        // The friction in a local set of lanes, each patch's box in registers.
        let mut mu_w: Lanes = [mu; WHEELS];
        for p in &self.patches {
            let patch = *p;
            for w in 0..WHEELS {
                mu_w[w] = if patch.holds(x[w], y[w]) {
                    patch.mu
                } else {
                    mu_w[w]
                };
            }
        }
        memo.mu = mu_w;
        memo.road_mu = mu;
        for w in 0..WHEELS {
            let [x0, x1, y0, y1] = Patch::free_box(&self.patches, x[w], y[w]);
            memo.patch_box[0][w] = x0;
            memo.patch_box[1][w] = x1;
            memo.patch_box[2][w] = y0;
            memo.patch_box[3][w] = y1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every piece's gradient is the derivative of its height (central differences).
    #[test]
    fn gradients_are_the_heights_derivatives() {
        let g = Ground {
            slope: [0.3, -0.2],
            features: vec![
                Feature::Bump {
                    x_m: 1.0,
                    length_m: 0.4,
                    height_m: 0.03,
                    span: Span::ALL,
                },
                Feature::Step {
                    x_m: 3.0,
                    height_m: -0.05,
                    rounding_m: 0.02,
                    wheel_radius_m: 0.0,
                    span: Span {
                        y_min_m: 0.0,
                        y_max_m: 1.0,
                    },
                },
                Feature::Step {
                    x_m: 7.0,
                    height_m: 0.03,
                    rounding_m: 0.01,
                    wheel_radius_m: 0.1,
                    span: Span::ALL,
                },
                Feature::Step {
                    x_m: 9.0,
                    height_m: -0.03,
                    rounding_m: 0.01,
                    wheel_radius_m: 0.1,
                    span: Span::ALL,
                },
                Feature::Trench {
                    x_m: 11.0,
                    width_m: 0.15,
                    depth_m: 0.04,
                    wheel_radius_m: 0.1,
                    span: Span::ALL,
                },
                Feature::Ramp {
                    x_m: 5.0,
                    length_m: 1.0,
                    height_m: 0.1,
                    span: Span::ALL,
                },
            ],
            heightmap: Some(HeightMap {
                origin_m: [0.0, -1.0],
                cell_m: 0.5,
                nx: 4,
                ny: 3,
                heights_m: vec![
                    0.0, 0.01, 0.03, 0.0, 0.02, 0.0, 0.01, 0.04, 0.0, 0.0, 0.02, 0.01,
                ],
            }),
            tracks: Some(Tracks {
                x0_m: 0.0,
                dx_m: 0.01,
                left_m: (0..1000).map(|i| 0.001 * (i as f64 * 0.05).sin()).collect(),
                right_m: (0..1000).map(|i| 0.001 * (i as f64 * 0.07).cos()).collect(),
                blend_m: 0.2,
            }),
            patches: Vec::new(),
        };
        let e = 1e-6;
        for &(x, y) in &[
            // Off the samples' knots (a piecewise-linear profile has no derivative there).
            (0.3037, 0.05),
            (1.1037, 0.3),
            (1.2737, -0.6),
            (2.9953, 0.5),
            (5.5037, -0.05),
            (0.7737, 0.02),
            (6.9537, -0.3),
            (9.0437, -0.3),
            (11.0237, -0.3),
            (11.0837, -0.3),
            (11.1337, -0.3),
        ] {
            let c = g.at(x, y, 0.8);
            let dx = (g.at(x + e, y, 0.8).height_m - g.at(x - e, y, 0.8).height_m) / (2.0 * e);
            let dy = (g.at(x, y + e, 0.8).height_m - g.at(x, y - e, 0.8).height_m) / (2.0 * e);
            assert!(
                (c.gradient[0] - dx).abs() < 1e-5,
                "dh/dx at ({x}, {y}): {} vs {dx}",
                c.gradient[0]
            );
            assert!(
                (c.gradient[1] - dy).abs() < 1e-5,
                "dh/dy at ({x}, {y}): {} vs {dy}",
                c.gradient[1]
            );
            // The fast step's eight-point query gives the reference step's values, bit for bit.
            let mut lanes = GroundLanes::default();
            let (xs, ys) = ([x, x + 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [y; WHEELS]);
            g.at_lanes(&xs, &ys, 0.8, &mut lanes);
            assert_eq!(lanes.height_m[0].to_bits(), c.height_m.to_bits());
            assert_eq!(lanes.gradient[0][0].to_bits(), c.gradient[0].to_bits());
            assert_eq!(lanes.gradient[1][0].to_bits(), c.gradient[1].to_bits());
            assert_eq!(lanes.mu[0], c.mu);
            assert_eq!(
                lanes.height_m[1].to_bits(),
                g.at(x + 0.1, y, 0.8).height_m.to_bits()
            );
        }
    }

    /// What the memo keeps changes nothing, nor do the map's vector reads: eight points creeping
    /// over a map's cells (and past its far edge) and across patches' edges (some exactly on
    /// an edge, one not a number) get the same bits from the memo, in the scalar step's code
    /// and in AVX2's where the CPU has it, as from a fresh query at every call, and a memo
    /// filled on one ground and then used on another gives the other's values.
    #[test]
    fn the_memo_gives_the_fresh_querys_bits() {
        /// The query as the AVX2 step compiles it.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn kept_avx2(
            g: &Ground,
            x: &Lanes,
            y: &Lanes,
            road: f64,
            memo: &mut GroundMemo,
            out: &mut GroundLanes,
        ) {
            g.at_lanes_kept::<true>(x, y, road, memo, out);
        }
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        let mut wide_memo = GroundMemo::default();
        let map = |scale: f64| HeightMap {
            origin_m: [-0.5, -0.5],
            cell_m: 0.05,
            nx: 40,
            ny: 30,
            heights_m: (0..1200)
                .map(|k| scale * ((k % 40) as f64 * 0.7).sin() * ((k / 40) as f64 * 0.3).cos())
                .collect(),
        };
        let patches = vec![
            Patch {
                x_min_m: 0.1,
                x_max_m: 0.4,
                y_min_m: -1.0,
                y_max_m: 0.2,
                mu: 0.3,
            },
            Patch {
                x_min_m: 0.3,
                x_max_m: 0.6,
                y_min_m: 0.0,
                y_max_m: 1.0,
                mu: 0.5,
            },
        ];
        let a = Ground {
            heightmap: Some(map(0.01)),
            patches: patches.clone(),
            ..Ground::flat()
        };
        let b = Ground {
            heightmap: Some(map(-0.02)),
            patches: patches[..1].to_vec(),
            ..Ground::flat()
        };
        let mut memo = GroundMemo::default();
        let mut refills = 0;
        for k in 0..2000 {
            let t = k as f64 * 0.0007;
            let mut x: Lanes = std::array::from_fn(|w| -0.2 + 0.1 * w as f64 + t);
            let y: Lanes = std::array::from_fn(|w| -0.3 + 0.05 * w as f64 + 0.2 * t);
            // On an edge now and then, and a lost wheel.
            if k % 97 == 0 {
                x[2] = 0.4;
            }
            if k == 1500 {
                x[5] = f64::NAN;
            }
            let g = if k < 1000 { &a } else { &b };
            let road = if k < 1700 { 0.8 } else { 0.7 };
            let boxes = memo.patch_box;
            let (mut kept, mut fresh) = (GroundLanes::default(), GroundLanes::default());
            memo.follow(g);
            g.at_lanes_kept::<false>(&x, &y, road, &mut memo, &mut kept);
            g.at_lanes(&x, &y, road, &mut fresh);
            refills += usize::from(boxes != memo.patch_box);
            let mut wide = kept;
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                wide_memo.follow(g);
                // SAFETY: the CPU has AVX2.
                unsafe { kept_avx2(g, &x, &y, road, &mut wide_memo, &mut wide) };
            }
            assert_eq!(
                format!("{wide:?}"),
                format!("{kept:?}"),
                "{k}: AVX2's query against the scalar's"
            );
            for w in 0..WHEELS {
                let p = g.at(x[w], y[w], road);
                assert_eq!(
                    kept.height_m[w].to_bits(),
                    fresh.height_m[w].to_bits(),
                    "{k} {w}"
                );
                assert_eq!(kept.height_m[w].to_bits(), p.height_m.to_bits(), "{k} {w}");
                assert_eq!(
                    kept.gradient[0][w].to_bits(),
                    p.gradient[0].to_bits(),
                    "{k} {w}"
                );
                assert_eq!(
                    kept.gradient[1][w].to_bits(),
                    p.gradient[1].to_bits(),
                    "{k} {w}"
                );
                assert_eq!(kept.mu[w].to_bits(), p.mu.to_bits(), "{k} {w}");
            }
        }
        // The memo was read more often than it was filled.
        assert!(refills > 20 && refills < 1000, "{refills} refills");
    }

    /// The last patch that holds a point gives its friction; outside every patch, the road's.
    #[test]
    fn later_patches_win() {
        let g = Ground {
            patches: vec![
                Patch {
                    x_min_m: 0.0,
                    x_max_m: 10.0,
                    y_min_m: 0.0,
                    y_max_m: 5.0,
                    mu: 0.2,
                },
                Patch {
                    x_min_m: 4.0,
                    x_max_m: 6.0,
                    y_min_m: -5.0,
                    y_max_m: 5.0,
                    mu: 0.5,
                },
            ],
            ..Ground::flat()
        };
        assert!(!g.is_flat() && Ground::flat().is_flat());
        assert_eq!(g.at(1.0, 1.0, 0.8).mu, 0.2);
        assert_eq!(g.at(5.0, 1.0, 0.8).mu, 0.5);
        assert_eq!(g.at(5.0, -1.0, 0.8).mu, 0.5);
        assert_eq!(g.at(1.0, -1.0, 0.8).mu, 0.8);
        let mut lanes = GroundLanes::default();
        let x = [1.0, 5.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let y = [1.0, 1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0];
        g.at_lanes(&x, &y, 0.8, &mut lanes);
        assert_eq!(&lanes.mu[..4], &[0.2, 0.5, 0.5, 0.8]);
    }
}
