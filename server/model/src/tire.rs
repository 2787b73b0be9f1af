//! Tire forces: a Magic Formula sized for the scaled tire, or TruckSim-style tables, both combined
//! over longitudinal and lateral slip; and the transient slip states that feed them.
//!
//! # Slip at low speed
//!
//! The textbook slip ratio `(ω·r − Vx)/|Vx|` divides by the speed and makes a 1 ms explicit step
//! unstable as the vehicle stops or starts; clamping the divisor lets a vehicle at rest creep
//! away. secv uses the tread-deflection form of the first-order relaxation-length model (Pacejka,
//! *Tire and Vehicle Dynamics*, §7; the same idea as Bernard and Clover's low-speed tire model):
//! each tire carries a longitudinal and a lateral deflection `u` with
//!
//! `du/dt = Vs − |Vx|·u/σ`
//!
//! where `Vs` is the sliding velocity of the contact patch and `σ` the relaxation length. The slip
//! seen by the force law is `u/σ` plus a carcass-damping term `τ·(du/dt)/σ`. At speed this relaxes
//! to the usual slip in a distance σ; at standstill it becomes a damped spring of stiffness
//! `C/σ`, so a parked vehicle stands still instead of drifting, and nothing is ever divided by
//! the speed. The deflection is bounded at the slip of full sliding so a spinning wheel at rest
//! cannot wind it up without end.

use crate::WHEELS;

use super::lanes::{self, Lanes};

/// The Magic Formula's coefficients, as a vehicle file gives them (`[tire.magic_formula]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagicFormulaCoefficients {
    /// Peak friction relative to the road's mu.
    pub peak_friction: f64,
    /// Fractional fall of the peak friction per unit of extra load over the nominal.
    pub load_sensitivity: f64,
    /// Slip stiffness per newton of load, dFx/dκ / Fz.
    pub slip_stiffness_per_load: f64,
    /// Cornering stiffness per newton of load at nominal load, dFy/dα / Fz, 1/rad.
    pub cornering_stiffness_per_load_per_rad: f64,
    /// Shape factor C, longitudinal.
    pub shape_x: f64,
    /// Curvature factor E, longitudinal.
    pub curvature_x: f64,
    /// Shape factor C, lateral.
    pub shape_y: f64,
    /// Curvature factor E, lateral.
    pub curvature_y: f64,
    /// Pneumatic trail at small slip angles, mm.
    pub pneumatic_trail_mm: f64,
    /// Slip angle at which the trail has fallen to zero, deg.
    pub trail_zero_slip_angle_deg: f64,
}

/// A force (or moment) against slip at several loads: the tables a table tire reads.
#[derive(Debug, Clone, PartialEq)]
pub struct SlipTable {
    /// Slip values (ratio, or degrees of slip angle), increasing.
    pub slips: Vec<f64>,
    /// Vertical loads, N, increasing.
    pub loads_n: Vec<f64>,
    /// Values, row-major over slips then loads.
    pub values: Vec<f64>,
}

/// Largest transient slip ratio the deflection state may reach (full sliding).
pub const MAX_SLIP_RATIO: f64 = 1.0;
/// Largest tangent of the transient slip angle the deflection state may reach (45 deg).
pub const MAX_TAN_SLIP_ANGLE: f64 = 1.0;

/// Forces and moment at one contact patch, in the wheel's ground frame (x along the wheel's
/// heading, y to its left).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TireForces {
    /// Longitudinal force, N.
    pub fx_n: f64,
    /// Lateral force, N.
    pub fy_n: f64,
    /// Aligning moment about the vertical, N·m.
    pub mz_nm: f64,
}

/// The horizontal force law of a tire.
// The formula carries its curve tables' headers inline: it is read eight times per step, and a
// box would put a pointer chase in front of each reading.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum TireModel {
    /// Magic Formula.
    MagicFormula(MagicFormula),
    /// Tables of force against slip at several loads (boxed: it is the larger variant).
    Table(Box<TableTire>),
}

impl TireModel {
    /// Forces for a slip ratio (positive when driving), a slip angle (positive when the tire is
    /// pushed to its left, so that positive slip gives positive Fy), a load and a road friction.
    ///
    /// Combined slip: each slip is normalised by the slip at which its pure curve peaks; the pure
    /// curves are read at the length of the normalised slip vector and the result is shared
    /// between x and y in the vector's direction. Both forces thus saturate together, on a friction
    /// ellipse, as a tire does.
    pub fn forces(&self, slip_ratio: f64, slip_angle_rad: f64, fz_n: f64, mu: f64) -> TireForces {
        if fz_n <= 0.0 {
            return TireForces::default();
        }
        match self {
            TireModel::MagicFormula(m) => m.forces(slip_ratio, slip_angle_rad, fz_n, mu),
            TireModel::Table(t) => t.forces(slip_ratio, slip_angle_rad, fz_n, mu),
        }
    }

    /// Small-slip stiffnesses at a load: (dFx/dκ in N, dFy/dα in N/rad).
    pub fn stiffnesses(&self, fz_n: f64, mu: f64) -> (f64, f64) {
        let h = 1e-5;
        (self.pure_x(h, fz_n, mu) / h, self.pure_y(h, fz_n, mu) / h)
    }

    fn pure_x(&self, kappa: f64, fz_n: f64, mu: f64) -> f64 {
        match self {
            TireModel::MagicFormula(m) => m.pure_x(kappa, fz_n, mu),
            TireModel::Table(t) => {
                t.lookup(&t.fx, kappa * t.slip_stretch(mu), fz_n) * mu / t.measured_mu
            }
        }
    }

    fn pure_y(&self, alpha_rad: f64, fz_n: f64, mu: f64) -> f64 {
        match self {
            TireModel::MagicFormula(m) => m.pure_y(alpha_rad, fz_n, mu),
            TireModel::Table(t) => {
                t.lookup(&t.fy, (alpha_rad * t.slip_stretch(mu)).to_degrees(), fz_n) * mu
                    / t.measured_mu
            }
        }
    }
}

/// Pacejka's Magic Formula `D·sin(C·atan(B·x − E·(B·x − atan(B·x))))` for each direction, with
/// the peak `D = mu·peak_friction·Fz·(1 − load_sensitivity·dfz)` and `B` set by the slip
/// stiffness, which grows in proportion to load.
#[derive(Debug, Clone)]
pub struct MagicFormula {
    c: MagicFormulaCoefficients,
    fz0_n: f64,
    inv_fz0: f64,
    /// Pneumatic trail at zero slip, m, and the inverse of the slip angle where it vanishes.
    trail0_m: f64,
    inv_trail_zero_rad: f64,
    /// The longitudinal curve over the normalised slip, tabulated.
    curve_x: Curve,
    /// The lateral curve over the normalised slip, tabulated.
    curve_y: Curve,
    /// `slip_stiffness_per_load/(bx_peak_x·C_x·peak_friction)`: the inverse peak slip ratio
    /// times `mu·L`.
    inv_peak_x: f64,
    /// `cornering_stiffness_per_load/(0.8·bx_peak_y·C_y·peak_friction)`: the inverse peak slip
    /// angle times `mu·L·(1 + z²)`.
    inv_peak_y: f64,
}

impl MagicFormula {
    /// Builds the formula from its coefficients and the nominal load.
    pub fn new(c: &MagicFormulaCoefficients, nominal_load_n: f64) -> Self {
        let bx_peak_x = peak_argument(c.shape_x, c.curvature_x);
        let bx_peak_y = peak_argument(c.shape_y, c.curvature_y);
        MagicFormula {
            c: *c,
            fz0_n: nominal_load_n,
            inv_fz0: 1.0 / nominal_load_n,
            trail0_m: c.pneumatic_trail_mm * 1e-3,
            inv_trail_zero_rad: 1.0 / c.trail_zero_slip_angle_deg.to_radians(),
            curve_x: Curve::new(Shape {
                peak_bx: bx_peak_x,
                c: c.shape_x,
                e: c.curvature_x,
            }),
            curve_y: Curve::new(Shape {
                peak_bx: bx_peak_y,
                c: c.shape_y,
                e: c.curvature_y,
            }),
            inv_peak_x: c.slip_stiffness_per_load / (bx_peak_x * c.shape_x * c.peak_friction),
            inv_peak_y: c.cornering_stiffness_per_load_per_rad
                / (0.8 * bx_peak_y * c.shape_y * c.peak_friction),
        }
    }

    fn peak_n(&self, fz_n: f64, mu: f64) -> f64 {
        mu * self.c.peak_friction * fz_n * self.load_factor(fz_n)
    }

    /// The load sensitivity of the peak, `1 − load_sensitivity·dfz`, at least 0.1.
    #[inline(always)]
    fn load_factor(&self, fz_n: f64) -> f64 {
        let dfz = fz_n * self.inv_fz0 - 1.0;
        lanes::max(1.0 - self.c.load_sensitivity * dfz, 0.1)
    }

    fn b_x(&self, fz_n: f64) -> f64 {
        // B·C·D is the slip stiffness; on mu 1 so that a slippery road lowers the peak, not the
        // small-slip stiffness (a tire's stiffness comes from its carcass, not from the road).
        let d = self.peak_n(fz_n, 1.0);
        self.c.slip_stiffness_per_load * fz_n / (self.c.shape_x * d)
    }

    fn b_y(&self, fz_n: f64) -> f64 {
        let d = self.peak_n(fz_n, 1.0);
        self.cornering_stiffness_n_per_rad(fz_n) / (self.c.shape_y * d)
    }

    /// Cornering stiffness, degressive with load: `k·Fz0·sin(2·atan(Fz/(2·Fz0)))/sin(2·atan(1/2))`,
    /// evaluated without trigonometry through `sin(2·atan(z)) = 2z/(1 + z²)`.
    pub fn cornering_stiffness_n_per_rad(&self, fz_n: f64) -> f64 {
        let shape = |f: f64| {
            let z = f / (2.0 * self.fz0_n);
            2.0 * z / (1.0 + z * z)
        };
        // shape(Fz0) = sin(2·atan(1/2)) = 0.8 exactly.
        self.c.cornering_stiffness_per_load_per_rad * self.fz0_n * shape(fz_n) / 0.8
    }

    /// Combined-slip forces (see [`TireModel::forces`]), with each load-dependent coefficient
    /// computed once. The step's budget is a few hundred nanoseconds for eight tires; the
    /// formula's `sin(C·atan(..))` depends, once the slip is normalised by the peak slip, on
    /// the normalised slip alone, so it is read from the tire's [`Curve`] tables instead of
    /// costing three `atan` and two `sin` per tire.
    fn forces(&self, slip_ratio: f64, slip_angle_rad: f64, fz_n: f64, mu: f64) -> TireForces {
        let (fx_n, fy_n, mz_nm) = self.combined(slip_ratio, slip_angle_rad, fz_n, mu);
        TireForces { fx_n, fy_n, mz_nm }
    }

    /// The forces of eight tires at once (loads of zero or less give none), written for the
    /// vectorised step: three passes over the tires, of which the first and last vectorise and
    /// the middle one fetches each tire's table cells; the rare tire whose slip lies past the
    /// tables' end (a wheel spinning at many times its peak slip) is then recomputed alone
    /// through [`MagicFormula::forces`]. The results are the same bits as eight calls of it.
    #[inline(always)]
    pub fn forces_lanes(
        &self,
        slip_ratio: &Lanes,
        slip_angle_rad: &Lanes,
        fz_n: &Lanes,
        mu: &Lanes,
        out: &mut [Lanes; 3],
    ) {
        let zero: Lanes = [0.0; WHEELS];
        // The normalised slips one array per field (an array of `Slips` is read a field at a
        // time, which the compiler did one or two tires at once).
        let (mut kx, mut ay, mut s, mut peak_over_m) = (zero, zero, zero, zero);
        let (mut cell, mut t) = ([0; WHEELS], zero);
        let mut past_end = false;
        for w in 0..WHEELS {
            let slips = self.normalise(slip_ratio[w], slip_angle_rad[w], fz_n[w], mu[w]);
            (kx[w], ay[w], s[w], peak_over_m[w]) = (slips.kx, slips.ay, slips.s, slips.peak_over_m);
            let (c, f) = Curve::locate(slips.s);
            (cell[w], t[w]) = (lanes::whole_to_index(c), f);
            past_end |= slips.s >= Curve::COARSE_END;
        }
        // The cells' cubics, fetched into one array per coefficient so that the next pass reads
        // vectors.
        let mut cubics = [zero; 8];
        for w in 0..WHEELS {
            let i = cell[w].min(Curve::CELLS - 1);
            let [a, b, c, d] = self.curve_x.cells[i];
            (cubics[0][w], cubics[1][w], cubics[2][w], cubics[3][w]) = (a, b, c, d);
            let [a, b, c, d] = self.curve_y.cells[i];
            (cubics[4][w], cubics[5][w], cubics[6][w], cubics[7][w]) = (a, b, c, d);
        }
        // Each curve's reading in a loop of its own (in one loop with the forces, the compiler
        // did them a tire at a time).
        let (mut per_slip_x, mut per_slip_y) = (zero, zero);
        for w in 0..WHEELS {
            let k = |j: usize| cubics[j][w];
            per_slip_x[w] = Curve::read([k(0), k(1), k(2), k(3)], t[w]);
        }
        for w in 0..WHEELS {
            let k = |j: usize| cubics[j][w];
            per_slip_y[w] = Curve::read([k(4), k(5), k(6), k(7)], t[w]);
        }
        for w in 0..WHEELS {
            let (cx, cy) = (per_slip_x[w], per_slip_y[w]);
            let slips = Slips {
                kx: kx[w],
                ay: ay[w],
                s: s[w],
                peak_over_m: peak_over_m[w],
            };
            let (fx, fy, mz) = self.combine(slip_angle_rad[w], &slips, cx, cy);
            let on = fz_n[w] > 0.0;
            out[0][w] = if on { fx } else { 0.0 };
            out[1][w] = if on { fy } else { 0.0 };
            out[2][w] = if on { mz } else { 0.0 };
        }
        if past_end {
            for w in 0..WHEELS {
                if s[w] >= Curve::COARSE_END && fz_n[w] > 0.0 {
                    let f = self.forces(slip_ratio[w], slip_angle_rad[w], fz_n[w], mu[w]);
                    (out[0][w], out[1][w], out[2][w]) = (f.fx_n, f.fy_n, f.mz_nm);
                }
            }
        }
    }

    /// The slips normalised by their peak slips, with one square root and one division that
    /// does not wait on the slips.
    ///
    /// The peak slips follow from B·C·D = slip stiffness and the peak of each curve at
    /// B·x = bx_peak: kp = bx_peak_x·mu/B_x and ap = bx_peak_y·mu/B_y. With D = mu·pf·Fz·L
    /// (L the load-sensitivity factor) and the degressive cornering stiffness
    /// k·Fz/(0.8·(1 + z²)), z = Fz/(2·Fz0), the load cancels out of both but for L and
    /// 1 + z² (see `inv_peak_*` in `new`): the normalised slips are `(kx, ay)/m` with
    /// `kx = κ·inv_peak_x·(1 + z²)`, `ay = α·inv_peak_y` and `m = mu·L·(1 + z²)`.
    /// The lateral slip is normalised as an angle: at the slips where the normalisation
    /// matters (near the peak, a few degrees) angle and tangent differ by well under 1 %.
    ///
    /// The force along the slip vector is `D·curve(s)`, shared out as `kx/|(kx, ay)|` and
    /// `ay/|(kx, ay)|`; with `|(kx, ay)| = s·m` that is `(D/m)·(curve(s)/s)·(kx, ay)`, and the
    /// tables hold `curve(s)/s` (see [`Curve`]): the one division is by `m`, which depends on
    /// the load alone, so that it runs beside the slips' arithmetic rather than after it.
    #[inline(always)]
    fn normalise(&self, slip_ratio: f64, slip_angle_rad: f64, fz_n: f64, mu: f64) -> Slips {
        let load = self.load_factor(fz_n);
        // Half of `load_factor`'s load ratio (the same product, computed once).
        let z = 0.5 * (fz_n * self.inv_fz0);
        let zz = 1.0 + z * z;
        let kx = slip_ratio * self.inv_peak_x * zz;
        let ay = slip_angle_rad * self.inv_peak_y;
        let inv_m = 1.0 / (mu.max(1e-3) * load * zz);
        Slips {
            kx,
            ay,
            s: (kx * kx + ay * ay).sqrt() * inv_m,
            peak_over_m: mu * self.c.peak_friction * fz_n * load * inv_m,
        }
    }

    /// `(Fx, Fy, Mz)`, the curves read by [`Curve::per_slip`].
    #[inline(always)]
    fn combined(
        &self,
        slip_ratio: f64,
        slip_angle_rad: f64,
        fz_n: f64,
        mu: f64,
    ) -> (f64, f64, f64) {
        let slips = self.normalise(slip_ratio, slip_angle_rad, fz_n, mu);
        let (cx, cy) = (
            self.curve_x.per_slip(slips.s),
            self.curve_y.per_slip(slips.s),
        );
        self.combine(slip_angle_rad, &slips, cx, cy)
    }

    /// The forces from the normalised slips and the two curves' values over their length
    /// (`curve(s)/s`, finite at zero slip, where the forces are zero with the slips).
    #[inline(always)]
    fn combine(
        &self,
        slip_angle_rad: f64,
        slips: &Slips,
        per_slip_x: f64,
        per_slip_y: f64,
    ) -> (f64, f64, f64) {
        // B·κ at κ = s·kp is s·bx_peak_x, and B·α at α = s·ap is s·bx_peak_y: neither
        // argument needs B itself, and each curve is a function of s alone.
        let fx_n = per_slip_x * slips.peak_over_m * slips.kx;
        let fy_n = per_slip_y * slips.peak_over_m * slips.ay;
        let mz_nm = -self.trail_m(slip_angle_rad) * fy_n;
        (fx_n, fy_n, mz_nm)
    }

    fn pure_x(&self, kappa: f64, fz_n: f64, mu: f64) -> f64 {
        let b = self.b_x(fz_n) / mu.max(1e-3);
        mf(
            b * kappa,
            self.c.shape_x,
            self.peak_n(fz_n, mu),
            self.c.curvature_x,
        )
    }

    fn pure_y(&self, alpha_rad: f64, fz_n: f64, mu: f64) -> f64 {
        let b = self.b_y(fz_n) / mu.max(1e-3);
        mf(
            b * alpha_rad,
            self.c.shape_y,
            self.peak_n(fz_n, mu),
            self.c.curvature_y,
        )
    }

    #[inline(always)]
    fn trail_m(&self, alpha_rad: f64) -> f64 {
        self.trail0_m * lanes::max(1.0 - alpha_rad.abs() * self.inv_trail_zero_rad, 0.0)
    }
}

/// A tire's slips normalised for its curves (see [`MagicFormula::normalise`]).
#[derive(Debug, Clone, Copy, Default)]
struct Slips {
    /// The normalised slips times `m`.
    kx: f64,
    ay: f64,
    /// Length of the normalised slip vector.
    s: f64,
    /// The peak force over `m`.
    peak_over_m: f64,
}

/// One Magic Formula curve with unit peak as a function of the slip normalised by its peak slip:
/// `sin(C·atan(u))` with `u = b − E·(b − atan b)` and `b = peak_bx·s`.
#[derive(Debug, Clone, Copy)]
struct Shape {
    peak_bx: f64,
    c: f64,
    e: f64,
}

impl Shape {
    /// Value and slope d/ds at `s`, in closed form.
    fn eval(&self, s: f64) -> (f64, f64) {
        let b = self.peak_bx * s;
        let u = b - self.e * (b - b.atan());
        let du_db = 1.0 - self.e * b * b / (1.0 + b * b);
        let (sin, cos) = (self.c * u.atan()).sin_cos();
        (sin, cos * self.c / (1.0 + u * u) * du_db * self.peak_bx)
    }
}

/// A [`Shape`] over the slip, `curve(s)/s`, tabulated once per tire and read by cubic Hermite
/// interpolation between exact values and exact slopes (each interval's cubic is stored, so a
/// reading is one Horner evaluation). The curve is odd in `s`, so `curve(s)/s` is even and
/// smooth, with the curve's slope as its value at zero. The table has two uniform parts: a fine
/// one up to eight times the peak slip, where the curve bends, and a coarse one up to 72
/// times, where it flattens; past that the closed form is evaluated. The reading times `s`
/// differs from the closed form by less than 1e-10 of the peak (a test checks it over the whole
/// range), far below any tire data's accuracy, and it is as smooth as the formula (continuous
/// value and slope), so the integrator sees no steps.
#[derive(Debug, Clone)]
struct Curve {
    shape: Shape,
    /// The cubic `[c0, c1, c2, c3]` in the fraction across each interval between knots: the fine
    /// part's, then the coarse part's (the knot at `FINE_END` ends the one and starts the other,
    /// each with its own spacing; the interval between those two copies is never read). A
    /// fixed length, so that a clamped index needs no bounds check.
    cells: std::sync::Arc<[[f64; 4]; Curve::CELLS]>,
}

impl Curve {
    /// Knots per unit of normalised slip in the fine part; the coarse one has a sixteenth.
    const FINE_PER_UNIT: f64 = 512.0;
    const COARSE_PER_UNIT: f64 = 32.0;
    /// End of the fine part, in multiples of the peak slip.
    const FINE_END: f64 = 8.0;
    /// End of the coarse part.
    const COARSE_END: f64 = 72.0;
    /// Intervals in each part.
    const FINE_INTERVALS: usize = 4096;
    const COARSE_INTERVALS: usize = 2048;
    /// Index of the coarse part's first knot.
    const COARSE_START: usize = Self::FINE_INTERVALS + 1;
    const KNOTS: usize = Self::COARSE_START + Self::COARSE_INTERVALS + 1;
    const CELLS: usize = Self::KNOTS - 1;

    fn new(shape: Shape) -> Self {
        let fine_ds = 1.0 / Self::FINE_PER_UNIT;
        let coarse_ds = 1.0 / Self::COARSE_PER_UNIT;
        let knots: Vec<[f64; 2]> = (0..Self::KNOTS)
            .map(|i| {
                let (s, ds) = if i <= Self::FINE_INTERVALS {
                    (i as f64 * fine_ds, fine_ds)
                } else {
                    let j = (i - Self::COARSE_START) as f64;
                    (Self::FINE_END + j * coarse_ds, coarse_ds)
                };
                let (value, slope) = shape.eval(s);
                // curve/s and its slope (curve'·s − curve)/s²; at zero, the curve's slope and,
                // the function being even, no slope.
                if s == 0.0 {
                    [slope, 0.0]
                } else {
                    [value / s, (slope * s - value) / (s * s) * ds]
                }
            })
            .collect();
        let cells: Vec<[f64; 4]> = knots
            .windows(2)
            .map(|k| Self::hermite(k[0], k[1]))
            .collect();
        let cells = match <Box<[[f64; 4]; Self::CELLS]>>::try_from(cells.into_boxed_slice()) {
            Ok(c) => c,
            // The length is the constant the map above runs to, less one.
            Err(_) => unreachable!("curve table length"),
        };
        Curve {
            shape,
            cells: cells.into(),
        }
    }

    /// `curve(s)/s` at a normalised slip `s >= 0`.
    #[inline(always)]
    fn per_slip(&self, s: f64) -> f64 {
        if s < Self::COARSE_END {
            self.table(s)
        } else {
            self.shape.eval(s).0 / s
        }
    }

    /// The table's reading at `s`, which the caller keeps below `COARSE_END` (beyond, the last
    /// interval is extrapolated); branch-free.
    #[inline(always)]
    fn table(&self, s: f64) -> f64 {
        let (cell, t) = Self::locate(s);
        Self::read(
            self.cells[lanes::whole_to_index(cell).min(Self::CELLS - 1)],
            t,
        )
    }

    /// The interval that holds `s` (as a float, at most the last one) and the fraction of the
    /// way across it. The interval's index is a whole float from 0 to the last cell's, which
    /// the callers convert by [`lanes::whole_to_index`].
    #[inline(always)]
    fn locate(s: f64) -> (f64, f64) {
        let fine = s < Self::FINE_END;
        let (base, u) = if fine {
            (0.0, s * Self::FINE_PER_UNIT)
        } else {
            (
                Self::COARSE_START as f64,
                (s - Self::FINE_END) * Self::COARSE_PER_UNIT,
            )
        };
        let cell = u.floor();
        (lanes::min(base + cell, (Self::CELLS - 1) as f64), u - cell)
    }

    /// The cubic Hermite between two knots `[value, slope × spacing]`, as coefficients in the
    /// fraction across the interval.
    fn hermite([y0, m0]: [f64; 2], [y1, m1]: [f64; 2]) -> [f64; 4] {
        let c2 = 3.0 * (y1 - y0) - 2.0 * m0 - m1;
        let c3 = 2.0 * (y0 - y1) + m0 + m1;
        [y0, m0, c2, c3]
    }

    /// A cell's cubic at fraction `t`, in Horner form.
    #[inline(always)]
    fn read([c0, c1, c2, c3]: [f64; 4], t: f64) -> f64 {
        c0 + t * (c1 + t * (c2 + t * c3))
    }
}

fn mf(bx: f64, c: f64, d: f64, e: f64) -> f64 {
    // With E = 0 (the longitudinal curve of the shipped tire) the inner arctangent drops out.
    let u = if e == 0.0 {
        bx
    } else {
        bx - e * (bx - bx.atan())
    };
    d * (c * u.atan()).sin()
}

/// The `B·x` at which the Magic Formula peaks: where `B·x − E·(B·x − atan(B·x)) = tan(π/(2C))`.
fn peak_argument(c: f64, e: f64) -> f64 {
    let target = (std::f64::consts::FRAC_PI_2 / c).tan();
    let g = |x: f64| x - e * (x - x.atan()) - target;
    // g is increasing for E < 1; bisect on a wide bracket.
    let (mut lo, mut hi) = (0.0_f64, 1e3_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 { hi = mid } else { lo = mid }
    }
    0.5 * (lo + hi)
}

/// Tire forces read from tables, interpolated in slip and load.
#[derive(Debug, Clone)]
pub struct TableTire {
    fx: SlipTable,
    fy: SlipTable,
    mz: Option<SlipTable>,
    measured_mu: f64,
    peak_slip_ratio: f64,
    peak_slip_angle_rad: f64,
}

impl TableTire {
    /// Builds the tire from its tables, measured on a road of friction `measured_mu`; the peak
    /// slips are read off the load column nearest the nominal load.
    pub fn new(
        fx: SlipTable,
        fy: SlipTable,
        mz: Option<SlipTable>,
        measured_mu: f64,
        nominal_load_n: f64,
    ) -> Self {
        let peak = |t: &SlipTable| -> f64 {
            let col = nearest(&t.loads_n, nominal_load_n);
            let n = t.loads_n.len();
            let mut best = (f64::MIN, 0.0);
            for (r, slip) in t.slips.iter().enumerate() {
                let v = t.values[r * n + col];
                if *slip > 0.0 && v > best.0 {
                    best = (v, *slip);
                }
            }
            best.1.max(1e-3)
        };
        let peak_slip_ratio = peak(&fx);
        let peak_slip_angle_rad = peak(&fy).to_radians();
        TableTire {
            fx,
            fy,
            mz,
            measured_mu,
            peak_slip_ratio,
            peak_slip_angle_rad,
        }
    }

    /// Combined-slip forces (see [`TireModel::forces`]) from the tables.
    fn forces(&self, slip_ratio: f64, slip_angle_rad: f64, fz_n: f64, mu: f64) -> TireForces {
        let scale = mu / self.measured_mu;
        // On another road the curve keeps its slope at zero slip and reaches its (scaled) peak
        // at a slip scaled alike: the table is read at the slip stretched by measured_mu / mu.
        let stretch = self.slip_stretch(mu);
        let sx = slip_ratio / self.peak_slip_ratio;
        let sy = slip_angle_rad / self.peak_slip_angle_rad;
        // The slips are bounded by the tread-deflection clamps: no overflow to guard against,
        // so a plain square root instead of the slower `hypot`.
        let s = (sx * sx + sy * sy).sqrt();
        let (fx_n, fy_n) = if s < 1e-12 {
            (0.0, 0.0)
        } else {
            let s_read = s * stretch;
            let fx0 = self.lookup(&self.fx, s_read * self.peak_slip_ratio, fz_n) * scale;
            let fy0 = self.lookup(
                &self.fy,
                (s_read * self.peak_slip_angle_rad).to_degrees(),
                fz_n,
            ) * scale;
            (fx0 * sx / s, fy0 * sy / s)
        };
        let mz_nm = match &self.mz {
            Some(tab) => self.lookup(tab, (slip_angle_rad * stretch).to_degrees(), fz_n) * scale,
            None => 0.0,
        };
        TireForces { fx_n, fy_n, mz_nm }
    }

    /// How much farther along its slip axis the table is read on a road of `mu`: the measured
    /// road's mu over this one's (the similarity method: a slippery road lowers the peak and
    /// brings it to a smaller slip, and leaves the slip stiffness as measured).
    fn slip_stretch(&self, mu: f64) -> f64 {
        self.measured_mu / mu.max(1e-3)
    }

    /// Bilinear in slip and load; slip beyond the table holds its edge; loads outside it scale the
    /// nearest column in proportion to load, so that the force vanishes with the load.
    fn lookup(&self, t: &SlipTable, slip: f64, fz_n: f64) -> f64 {
        let n = t.loads_n.len();
        let (r, fr) = bracket(&t.slips, slip);
        let at = |c: usize| {
            let a = t.values[r * n + c];
            let b = t.values[(r + 1) * n + c];
            a + (b - a) * fr
        };
        let first = t.loads_n[0];
        let last = t.loads_n[n - 1];
        if fz_n <= first || n == 1 {
            let c = if fz_n <= first { 0 } else { n - 1 };
            return at(c) * fz_n / t.loads_n[c];
        }
        if fz_n >= last {
            return at(n - 1) * fz_n / last;
        }
        let (c, fc) = bracket(&t.loads_n, fz_n);
        at(c) + (at(c + 1) - at(c)) * fc
    }
}

fn nearest(axis: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (i, v) in axis.iter().enumerate() {
        if (v - x).abs() < (axis[best] - x).abs() {
            best = i;
        }
    }
    best
}

/// Cell of a sorted (not necessarily even) axis that holds `x`, and the fraction across it;
/// outside the axis the edge cell with the fraction clamped.
fn bracket(axis: &[f64], x: f64) -> (usize, f64) {
    let n = axis.len();
    if n < 2 {
        return (0, 0.0);
    }
    // Binary search: no allocation, O(log n).
    let (mut lo, mut hi) = (0usize, n - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if axis[mid] <= x { lo = mid } else { hi = mid }
    }
    let f = ((x - axis[lo]) / (axis[lo + 1] - axis[lo])).clamp(0.0, 1.0);
    (lo, if f.is_nan() { 0.0 } else { f })
}

/// Tabulates a Magic Formula tire in the CSV table format, for users who want a starting table
/// and for checking that the table tire reproduces the formula.
pub fn tabulate(mf: &MagicFormula, loads_n: &[f64], mu: f64) -> (SlipTable, SlipTable, SlipTable) {
    let slips: Vec<f64> = (-40..=40).map(|i| i as f64 * 0.025).collect();
    let angles: Vec<f64> = (-40..=40).map(|i| i as f64 * 0.5).collect();
    let fill = |xs: &[f64], f: &dyn Fn(f64, f64) -> f64| {
        let mut v = Vec::with_capacity(xs.len() * loads_n.len());
        for x in xs {
            for fz in loads_n {
                v.push(f(*x, *fz));
            }
        }
        v
    };
    let fx = SlipTable {
        slips: slips.clone(),
        loads_n: loads_n.to_vec(),
        values: fill(&slips, &|k, fz| mf.pure_x(k, fz, mu)),
    };
    let fy = SlipTable {
        slips: angles.clone(),
        loads_n: loads_n.to_vec(),
        values: fill(&angles, &|a, fz| mf.pure_y(a.to_radians(), fz, mu)),
    };
    let mz = SlipTable {
        slips: angles.clone(),
        loads_n: loads_n.to_vec(),
        values: fill(&angles, &|a, fz| {
            -mf.trail_m(a.to_radians()) * mf.pure_y(a.to_radians(), fz, mu)
        }),
    };
    (fx, fy, mz)
}

/// The Magic Formula of the shipped vehicle files (`[tire.magic_formula]` of
/// `scenarios/vehicles/secv.toml` and `secv-corrected.toml`), written out for the model's own
/// tests, since the model reads no files; `server/tests/physics.rs` checks that the two agree.
#[doc(hidden)]
pub const SHIPPED_FORMULA: MagicFormulaCoefficients = MagicFormulaCoefficients {
    peak_friction: 1.0,
    load_sensitivity: 0.1,
    slip_stiffness_per_load: 12.0,
    cornering_stiffness_per_load_per_rad: 8.0,
    shape_x: 1.65,
    curvature_x: 0.0,
    shape_y: 1.3,
    curvature_y: -1.0,
    pneumatic_trail_mm: 6.5,
    trail_zero_slip_angle_deg: 8.0,
};

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;

    /// The tabulated curves read the closed form to within 1e-10 of the peak over the whole
    /// range of normalised slip, across both segment joints and past the tables' end.
    #[test]
    fn curves_match_the_closed_form() {
        for (c, e) in [(1.65, 0.0), (1.3, -1.0), (1.9, 0.5), (1.2, -5.0)] {
            let shape = Shape {
                peak_bx: peak_argument(c, e),
                c,
                e,
            };
            let curve = Curve::new(shape);
            let mut worst: f64 = 0.0;
            let n = 400_000;
            for i in 0..=n {
                let s = 100.0 * f64::from(i) / f64::from(n);
                worst = worst.max((curve.per_slip(s) * s - shape.eval(s).0).abs());
            }
            eprintln!("C {c} E {e}: worst difference {worst:e}");
            assert!(worst < 1e-10, "C {c} E {e}: worst difference {worst:e}");
            // The peak sits at s = 1 with unit value.
            assert!((curve.per_slip(1.0) - 1.0).abs() < 1e-12);
        }
    }

    /// The Magic Formula of the shipped vehicle files, at their nominal load.
    fn shipped_formula() -> MagicFormula {
        MagicFormula::new(&SHIPPED_FORMULA, 45.3)
    }

    /// Eight tires at once give the same bits as eight single calls, on the tables and past
    /// their end.
    #[test]
    fn lanes_equal_single_calls() {
        let m = shipped_formula();
        let model = TireModel::MagicFormula(m.clone());
        let mut past_end = 0;
        for mu in [0.05, 0.8] {
            for k in 0..2000 {
                let x = f64::from(k);
                let kappa: Lanes = std::array::from_fn(|w| 3.0 * (0.37 * x + w as f64).sin());
                let alpha: Lanes = std::array::from_fn(|w| 0.8 * (0.23 * x - w as f64).cos());
                let fz: Lanes = std::array::from_fn(|w| 60.0 * (0.11 * x + w as f64).sin());
                let mut out = [[0.0; WHEELS]; 3];
                m.forces_lanes(&kappa, &alpha, &fz, &[mu; WHEELS], &mut out);
                for w in 0..WHEELS {
                    let one = model.forces(kappa[w], alpha[w], fz[w], mu);
                    assert_eq!(
                        [out[0][w], out[1][w], out[2][w]],
                        [one.fx_n, one.fy_n, one.mz_nm]
                    );
                    if fz[w] > 0.0
                        && m.normalise(kappa[w], alpha[w], fz[w], mu).s > Curve::COARSE_END
                    {
                        past_end += 1;
                    }
                }
            }
        }
        assert!(past_end > 100, "only {past_end} tires past the tables' end");
    }

    /// Pure slip through the combined-slip path (peak slips from the cancelled-out algebra,
    /// tabulated curves) equals the closed-form pure curves, on every load and road.
    #[test]
    fn combined_path_reproduces_the_pure_curves() {
        let m = shipped_formula();
        for fz in [5.0, 20.0, 45.0, 90.0, 200.0] {
            for mu in [0.1, 0.3, 0.8, 1.0] {
                let tol = 1e-9 * m.peak_n(fz, mu);
                for i in -200..=200 {
                    let k = f64::from(i) * 0.005;
                    let a = f64::from(i) * 0.004;
                    let fx = m.forces(k, 0.0, fz, mu).fx_n;
                    let fy = m.forces(0.0, a, fz, mu).fy_n;
                    assert!(
                        (fx - m.pure_x(k, fz, mu)).abs() < tol,
                        "Fx({k}, {fz} N, mu {mu})"
                    );
                    assert!(
                        (fy - m.pure_y(a, fz, mu)).abs() < tol,
                        "Fy({a}, {fz} N, mu {mu})"
                    );
                }
            }
        }
    }

    /// A table measured on one road, used on another: the similarity method keeps the slip
    /// stiffness (as the Magic Formula does) and scales the peak by the roads' mu. A table
    /// tabulated from the formula on mu 1 gives the formula's stiffness and peak on mu 0.3.
    #[test]
    fn table_on_another_road_keeps_its_stiffness_and_scales_its_peak() {
        let m = shipped_formula();
        let (fx, fy, mz) = tabulate(&m, &[10.0, 25.0, 45.0, 70.0, 100.0], 1.0);
        let table = TireModel::Table(Box::new(TableTire::new(fx, fy, Some(mz), 1.0, 45.3)));
        let formula = TireModel::MagicFormula(m.clone());
        for mu in [1.0, 0.3] {
            let (kx_t, ky_t) = table.stiffnesses(45.3, mu);
            let (kx_f, ky_f) = formula.stiffnesses(45.3, mu);
            for (t, f, what) in [(kx_t, kx_f, "slip"), (ky_t, ky_f, "cornering")] {
                assert!(
                    (t - f).abs() < 0.03 * f,
                    "mu {mu}: table {what} stiffness {t:.2} against the formula's {f:.2}"
                );
            }
            let peak = |tm: &TireModel| {
                (0..=400)
                    .map(|i| tm.forces(0.0, f64::from(i) * 0.001, 45.3, mu).fy_n.abs())
                    .fold(0.0, f64::max)
            };
            let (pt, pf) = (peak(&table), peak(&formula));
            assert!(
                (pt - pf).abs() < 0.03 * pf,
                "mu {mu}: table peak {pt:.2} N against the formula's {pf:.2} N"
            );
        }
    }
}
