//! `secv-server run` of a fleet scenario: every vehicle stepped offline as fast as the CPU
//! allows on a set of workers, one CSV per vehicle (`DIR/<id>.csv`, the single vehicle's
//! columns), a Rerun recording of them all, and the collisions as they happen.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::sim::StepConfig;
use crate::sim::fleet::Fleet;

/// What `run` of a fleet may write.
#[derive(Debug, Clone, Default)]
pub struct FleetRecord {
    /// A folder for one CSV per vehicle.
    pub csv_dir: Option<PathBuf>,
    /// A Rerun recording of every vehicle (`record::fleet_rrd`).
    pub rrd: Option<PathBuf>,
    /// The recording's pose rate at most, Hz.
    pub record_hz: Option<f64>,
}

/// What a fleet's run did.
#[derive(Debug, Clone)]
pub struct FleetSummary {
    /// Vehicles.
    pub vehicles: usize,
    /// Worker threads.
    pub workers: usize,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time of the ticks (the build and the files' opening excluded), s.
    pub wall_s: f64,
    /// Wall time of the fleet's build, s.
    pub build_s: f64,
    /// Pairs of bodies that started to touch.
    pub collisions: u64,
    /// The first collisions, as (time, one id, the other).
    pub first_collisions: Vec<(f64, String, String)>,
    /// Cones struck, over every vehicle.
    pub cones_struck: u64,
}

/// A fleet's CSV files: `DIR/<id>.csv` each, with the single vehicle's columns (and the
/// ground's when the fleet stands on one), and where each is.
pub type CsvFiles = Vec<(PathBuf, BufWriter<std::fs::File>)>;

/// Creates `dir` and one CSV per vehicle `fleet` steps (all but in a world split over daemons)
/// in it, each with its header line (and the ground's columns when the fleet stands on one).
pub fn csv_files(dir: &Path, fleet: &Fleet) -> anyhow::Result<CsvFiles> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let ground = on_ground(fleet);
    let mut out = Vec::new();
    for (id, _) in fleet.ids().iter().zip(fleet.owned()).filter(|(_, o)| **o) {
        let path = dir.join(format!("{}.csv", id.as_str()));
        let file = std::fs::File::create(&path)
            .with_context(|| format!("{}: cannot create", path.display()))?;
        let mut w = BufWriter::new(file);
        writeln!(w, "{}", crate::csv::header(ground))
            .with_context(|| format!("{}: cannot write", path.display()))?;
        out.push((path, w));
    }
    Ok(out)
}

/// Whether a fleet stands on a ground (its CSVs then have the ground's columns).
pub fn on_ground(fleet: &Fleet) -> bool {
    fleet
        .sims()
        .first()
        .is_some_and(|s| s.vehicle().ground().is_some())
}

/// Writes each vehicle's state as it is now (each the fleet steps), a row in its CSV.
pub fn write_rows(csvs: &mut CsvFiles, fleet: &Fleet) -> anyhow::Result<()> {
    let own = fleet.sims().iter().zip(fleet.owned());
    write_states(
        csvs,
        own.filter(|(_, o)| **o).map(|(s, _)| s.state_msg()),
        on_ground(fleet),
    )
}

/// Writes one state per vehicle, in the fleet's order, a row in each CSV.
pub fn write_states(
    csvs: &mut CsvFiles,
    states: impl Iterator<Item = secv_schemas::wire::StateMsg>,
    ground: bool,
) -> anyhow::Result<()> {
    for (m, (path, w)) in states.zip(csvs.iter_mut()) {
        crate::csv::write_row(w, &m, ground)
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

/// Flushes every CSV.
pub fn finish(csvs: CsvFiles) -> anyhow::Result<()> {
    for (path, mut w) in csvs {
        w.flush()
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

/// Collisions kept by name in the summary.
const NAMED_COLLISIONS: usize = 20;

/// Runs a fleet scenario to its end.
pub fn run(scenario: &Path, record: &FleetRecord, workers: usize) -> anyhow::Result<FleetSummary> {
    let config = StepConfig::SECV_1KHZ;
    let started = std::time::Instant::now();
    let mut fleet = Fleet::load(scenario, config, workers)?;
    let build_s = started.elapsed().as_secs_f64();
    let mut csvs = match &record.csv_dir {
        Some(dir) => csv_files(dir, &fleet)?,
        None => Vec::new(),
    };
    #[cfg(feature = "rerun")]
    let mut rrd = match &record.rrd {
        Some(f) => Some(crate::record::fleet_rrd::FleetRrd::create(
            f,
            &format!("secv run {}", scenario.display()),
            &fleet,
            record.record_hz,
        )?),
        None => None,
    };
    #[cfg(not(feature = "rerun"))]
    if let Some(f) = &record.rrd {
        anyhow::bail!(
            "{}: this build of secv has no Rerun recording (built without the `rerun` feature)",
            f.display()
        );
    }
    let ticks = fleet.duration_ticks();
    let mut first_collisions = Vec::new();
    let t0 = std::time::Instant::now();
    for _ in 0..ticks {
        fleet.step();
        for c in fleet.collisions() {
            if first_collisions.len() < NAMED_COLLISIONS {
                let id = |i: u32| fleet.ids()[i as usize].as_str().to_string();
                first_collisions.push((fleet.tick() as f64 * config.dt_s(), id(c.a), id(c.b)));
            }
        }
        #[cfg(feature = "rerun")]
        if let Some(r) = rrd.as_mut() {
            r.push(&fleet)?;
        }
        write_rows(&mut csvs, &fleet)?;
    }
    let wall_s = t0.elapsed().as_secs_f64();
    #[cfg(feature = "rerun")]
    if let Some(r) = rrd {
        r.finish()?;
    }
    finish(csvs)?;
    Ok(FleetSummary {
        vehicles: fleet.ids().len(),
        workers: fleet.workers(),
        sim_s: ticks as f64 * config.dt_s(),
        wall_s,
        build_s,
        collisions: fleet.collisions_total(),
        first_collisions,
        cones_struck: fleet
            .sims()
            .iter()
            .map(|s| u64::from(s.cones_struck()))
            .sum(),
    })
}
