//! A world read once into memory: a scenario, the vehicle it names, that vehicle's tire tables,
//! its height map and sensor preset, as texts and bytes ([`TapeWorld`]), and the simulation
//! built from it ([`Sim::from_world`]). Nothing is read from disk after [`world_of`], so a world
//! can be sent, taped and replayed.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use secv_schemas::scenario::ScenarioFile;
use secv_schemas::tape::TapeWorld;
use secv_schemas::tire_table::TireTable;
use secv_schemas::vehicle::{TireKind, TireTables, VehicleFile};

use crate::{Sim, StepConfig, params};

fn read(p: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))
}

/// Reads a scenario, the vehicle it names and the vehicle's tire tables into memory.
pub fn world_of(scenario: &Path) -> anyhow::Result<TapeWorld> {
    world_of_text(scenario, read(scenario)?)
}

/// The world of scenario text as if read from `scenario` (its vehicle path resolves against
/// that path's folder): the vehicle and its tire tables are read from disk.
pub fn world_of_text(scenario: &Path, scenario_toml: String) -> anyhow::Result<TapeWorld> {
    let parsed = ScenarioFile::parse(scenario, &scenario_toml)?;
    let (vehicle_toml, tables) = vehicle_files(&parsed.vehicle_path())?;
    let heightmap = match parsed.heightmap_path() {
        Some(file) => {
            let len = std::fs::metadata(&file)
                .with_context(|| format!("{}: cannot read", file.display()))?
                .len();
            if len > secv_schemas::scenario::MAX_HEIGHTMAP_BYTES {
                anyhow::bail!(
                    "{}: {len} bytes, a height map has at most {}",
                    file.display(),
                    secv_schemas::scenario::MAX_HEIGHTMAP_BYTES
                );
            }
            Some(std::fs::read(&file).with_context(|| format!("{}: cannot read", file.display()))?)
        }
        None => None,
    };
    Ok(TapeWorld {
        scenario_name: scenario
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        scenario_toml,
        vehicle_toml,
        tables,
        heightmap,
        sensors_preset: parsed
            .sensors
            .is_some()
            .then(|| secv_schemas::sensors::SECV_PRESET.to_string()),
    })
}

/// The name of the scenario the program serves when given none.
pub const DEFAULT_SCENARIO_NAME: &str = "dlc-1kmh.toml";

/// The world the program serves when given no scenario: `scenarios/dlc-1kmh.toml` and its
/// vehicle (`vehicles/secv-corrected.toml`, a magic-formula tire: no tables), built into the
/// program so that it serves the same world wherever it is installed and started.
pub fn default_world() -> TapeWorld {
    TapeWorld {
        scenario_name: DEFAULT_SCENARIO_NAME.to_string(),
        scenario_toml: include_str!("../../../scenarios/dlc-1kmh.toml").to_string(),
        vehicle_toml: include_str!("../../../scenarios/vehicles/secv-corrected.toml").to_string(),
        tables: Vec::new(),
        heightmap: None,
        sensors_preset: None,
    }
}

/// The world with its vehicle (and that vehicle's tire tables) read from `vehicle` instead.
pub fn with_vehicle(world: &TapeWorld, vehicle: &Path) -> anyhow::Result<TapeWorld> {
    let (vehicle_toml, tables) = vehicle_files(vehicle)?;
    Ok(TapeWorld {
        vehicle_toml,
        tables,
        ..world.clone()
    })
}

/// A vehicle file's text and its tire tables' (by the relative path the vehicle names them).
fn vehicle_files(vehicle: &Path) -> anyhow::Result<(String, Vec<(String, String)>)> {
    let text = read(vehicle)?;
    let v = VehicleFile::parse(vehicle, &text)?;
    let tables = table_paths(&v)
        .into_iter()
        .map(|rel| Ok((rel.display().to_string(), read(&v.resolve(&rel))?)))
        .collect::<anyhow::Result<_>>()?;
    Ok((text, tables))
}

fn table_paths(v: &VehicleFile) -> Vec<PathBuf> {
    match (&v.tire.kind, &v.tire.table) {
        (TireKind::Table, Some(t)) => [Some(&t.fx_csv), Some(&t.fy_csv), t.mz_csv.as_ref()]
            .into_iter()
            .flatten()
            .cloned()
            .collect(),
        _ => Vec::new(),
    }
}

/// The scenario and vehicle of a world, parsed from its texts (nothing is read from disk: the
/// names only label errors).
pub fn parse_world(
    world: &TapeWorld,
) -> anyhow::Result<(ScenarioFile, VehicleFile, Option<TireTables>)> {
    let mut scenario = ScenarioFile::parse(Path::new(&world.scenario_name), &world.scenario_toml)?;
    match (&scenario.ground.heightmap, &world.heightmap) {
        (Some(_), Some(bytes)) => scenario.attach_heightmap(bytes)?,
        (Some(h), None) => anyhow::bail!(
            "the world has no height map {} for its ground",
            h.file.display()
        ),
        _ => {}
    }
    let vpath = scenario.vehicle_path();
    let vehicle = VehicleFile::parse(&vpath, &world.vehicle_toml)?;
    let table = |rel: &Path, slip: &str| -> anyhow::Result<TireTable> {
        let key = rel.display().to_string();
        let text = world
            .tables
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, t)| t)
            .ok_or_else(|| anyhow!("the world has no tire table {key}"))?;
        Ok(TireTable::parse(&vehicle.resolve(rel), text, slip)?)
    };
    let tables = match (&vehicle.tire.kind, &vehicle.tire.table) {
        (TireKind::Table, Some(t)) => Some(TireTables {
            fx: table(&t.fx_csv, "slip_ratio")?,
            fy: table(&t.fy_csv, "slip_angle_deg")?,
            mz: match &t.mz_csv {
                Some(p) => Some(table(p, "slip_angle_deg")?),
                None => None,
            },
        }),
        _ => None,
    };
    Ok((scenario, vehicle, tables))
}

impl Sim {
    /// The simulation of a world: the one constructor `run`, `serve`, `replay`, the bench and
    /// the Python package build theirs with. (A sweep that varies the parameters builds its
    /// variants with [`Sim::new`] from the parts [`parse_world`] gives.)
    pub fn from_world(world: &TapeWorld, config: StepConfig) -> anyhow::Result<Sim> {
        let (scenario, vehicle, tables) = parse_world(world)?;
        if !scenario.fleet.is_empty() {
            anyhow::bail!(
                "{}: a fleet of {} vehicles ([[fleet]]): build it with secv_sim::fleet::Fleet",
                world.scenario_name,
                scenario.fleet.len()
            );
        }
        let p = params::params_from(&vehicle, tables).map_err(anyhow::Error::msg)?;
        let mut sim = Sim::new(&scenario, p, config);
        fit_sensors(&mut sim, world, &scenario)?;
        Ok(sim)
    }
}

/// Fits a world's simulation with the sensors its scenario names, laid over the preset the
/// world holds (the built-in one for a world that holds none).
pub fn fit_sensors(
    sim: &mut Sim,
    world: &TapeWorld,
    scenario: &ScenarioFile,
) -> anyhow::Result<()> {
    let preset = world
        .sensors_preset
        .as_deref()
        .unwrap_or(secv_schemas::sensors::SECV_PRESET);
    sim.fit_sensors(&scenario.path, scenario.sensors_config(preset)?)?;
    Ok(())
}
