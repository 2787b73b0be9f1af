//! The command tape: everything a run's tick applied, in tick order, after a header that holds
//! everything needed to rebuild the run (file contents, not paths).
//!
//! # Layout
//!
//! ```text
//! "SECVTAPE" (8 bytes)  tape version (u16 LE)  schema version (u16 LE)
//! frame(TapeHeader)  frame(TapeRecord)  frame(TapeRecord) ...
//! frame(x) = length of postcard(x) (u32 LE)  postcard(x)  CRC-32 of postcard(x) (u32 LE)
//! ```
//!
//! The two versions come before any postcard, so that a tape of another format is named as such
//! instead of failing to decode. Each frame carries its own checksum: a flipped byte anywhere is
//! an error that names the frame. A frame cut short at the end of the file is what a killed
//! writer leaves; [`TapeReader`] reports it as [`TapeEnd::Truncated`] and everything before it
//! stands.

use std::io::Read;

use serde::{Deserialize, Serialize};

use crate::SCHEMA_VERSION;
use crate::vehicle::WHEELS;
use crate::wire::{SpeedCmd, WheelCmd, WireSteeringMode};

/// The first bytes of every tape.
pub const TAPE_MAGIC: [u8; 8] = *b"SECVTAPE";

/// Version of the tape's own layout; bumped on any incompatible change. Records of new kinds
/// are added after the others (`Placement` and `Body` were): a tape of an earlier build reads
/// as before, and one holding a record an earlier build does not know stops it at that record.
pub const TAPE_VERSION: u16 = 1;

/// Largest frame, bytes: a world's files (scenario, vehicle, tire tables) fit many times over; a
/// length beyond it is corruption, not a big record.
pub const MAX_FRAME_BYTES: u32 = 16 << 20;

/// What a simulation was built from: the files' contents, as read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TapeWorld {
    /// The scenario's file name (for the report; nothing is read from it).
    pub scenario_name: String,
    /// The scenario file.
    pub scenario_toml: String,
    /// The vehicle file it names.
    pub vehicle_toml: String,
    /// Tire tables the vehicle names, as (the vehicle's relative path, contents).
    pub tables: Vec<(String, String)>,
    /// The bytes of the height map the scenario's ground names, if it names one.
    #[serde(default)]
    pub heightmap: Option<Vec<u8>>,
    /// The text of the sensors' preset the scenario's `[sensors]` is laid over, if it has one
    /// (so that a replay measures with the preset the run had).
    #[serde(default)]
    pub sensors_preset: Option<String>,
}

/// The tape's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TapeHeader {
    /// The version of the program that wrote it (`CARGO_PKG_VERSION`).
    pub build: String,
    /// `serve` or `run`.
    pub job: String,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Integration sub-steps per tick.
    pub substeps: u32,
    /// Settling time before t = 0, s.
    pub settle_s: f64,
    /// Command watchdog, s.
    pub watchdog_s: f64,
    /// The first world.
    pub world: TapeWorld,
    /// A fleet's other vehicle files, as (the name its `[[fleet]]` entries give, a world with
    /// it), as `secv_sim::fleet::FleetWorld` holds them; empty for a single vehicle.
    pub fleet_vehicles: Vec<(String, TapeWorld)>,
}

/// A command as the tick applied it (after checking). Unboxed like the tick's own command
/// type: the wheels variant is the common one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(clippy::large_enum_variant)]
pub enum TapeCommand {
    /// A driver command.
    Driver {
        /// Speed demand.
        speed: SpeedCmd,
        /// Steering-wheel angle, rad.
        steering_wheel_rad: f64,
        /// Steering mode.
        mode: WireSteeringMode,
    },
    /// A wheels command.
    Wheels([WheelCmd; WHEELS]),
}

/// One input the tick applied, or a mark of how far the run got. `tick` is the simulation's
/// tick when it was applied: before the step from `tick` to `tick + 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TapeRecord {
    /// A controller joined into `slot`.
    Join {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
        /// Its name.
        name: String,
        /// Whether it steps in lockstep.
        lockstep: bool,
    },
    /// A controller's token went: its commands were released.
    Leave {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
    },
    /// An accepted command from `slot`.
    Command {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
        /// The command.
        cmd: TapeCommand,
    },
    /// `srv/step` granted `ticks` (lockstep pacing; changes nothing simulated).
    Step {
        /// Tick.
        tick: u64,
        /// Ticks granted.
        ticks: u32,
    },
    /// The world was replaced (reset or scenario swap) at `tick` of the old one; the new one
    /// starts at its own tick 0.
    World {
        /// Tick of the old world.
        tick: u64,
        /// The new world.
        world: TapeWorld,
    },
    /// The watchdog tripped (`true`) or recovered, at `tick` (a consequence of the inputs,
    /// kept so that a replay can check it reaches the same).
    Watchdog {
        /// Tick.
        tick: u64,
        /// Tripped.
        tripped: bool,
    },
    /// The run has reached `tick` with every input before it on the tape.
    Progress {
        /// Tick.
        tick: u64,
    },
    /// The run ended at `tick` (written on a clean stop).
    End {
        /// Tick.
        tick: u64,
    },
    /// A record of one vehicle of a fleet (its `Join`, `Leave` or `Command`, or for a daemon of
    /// a split world another daemon's vehicle's `Body`): `vehicle` is its index in the fleet's
    /// order. A fleet's tape has its inputs in these, and `Progress` and `End` for the whole
    /// fleet.
    Of {
        /// The vehicle's index.
        vehicle: u32,
        /// The record.
        record: Box<TapeRecord>,
    },
    /// The vehicles a daemon of a world split over several stepped (`serve --own`), by index
    /// in the fleet's order: its tape's first record. The other vehicles' bodies are on its
    /// tape as its contacts met them.
    Placement {
        /// The indices of its own vehicles, rising.
        owned: Vec<u32>,
    },
    /// Another daemon's vehicle, in `Of`, as this daemon's contacts met it from `tick` on: its
    /// body as its daemon reported it, or `None` where its daemon was lost and it left the
    /// contacts.
    Body {
        /// Tick.
        tick: u64,
        /// The body.
        body: Option<TapeBody>,
    },
}

/// Another daemon's vehicle's body as the contacts read it (`secv_sim::fleet::RemoteBody`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TapeBody {
    /// Mass-centre position in the world, x and y, m.
    pub position_m: [f64; 2],
    /// Heading, rad.
    pub yaw_rad: f64,
    /// Body-frame velocity, forward and left, m/s.
    pub velocity_mps: [f64; 2],
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

/// Why a tape cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum TapeError {
    /// Not a tape.
    #[error("not a secv tape (it does not start with SECVTAPE)")]
    NotATape,
    /// Another layout version.
    #[error("tape version {found}, this build reads {TAPE_VERSION}")]
    TapeVersion {
        /// Found.
        found: u16,
    },
    /// Another schema version.
    #[error("tape of schema version {found}, this build reads {SCHEMA_VERSION}")]
    Schema {
        /// Found.
        found: u16,
    },
    /// The header is incomplete.
    #[error("the header is cut short at byte {at}")]
    TruncatedHeader {
        /// Offset.
        at: u64,
    },
    /// A frame failed its checksum or its decoding.
    #[error("frame {index} at byte {at} is corrupt ({why})")]
    Corrupt {
        /// Frame number (0 is the header).
        index: u64,
        /// Offset.
        at: u64,
        /// What failed.
        why: String,
    },
    /// Reading failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Encodes one frame.
pub fn frame<T: Serialize>(value: &T) -> Vec<u8> {
    let body = postcard::to_allocvec(value).unwrap_or_default();
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    out
}

/// The bytes a tape starts with: magic, versions and the framed header.
pub fn preamble(header: &TapeHeader) -> Vec<u8> {
    let mut out = TAPE_MAGIC.to_vec();
    out.extend_from_slice(&TAPE_VERSION.to_le_bytes());
    out.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    out.extend_from_slice(&frame(header));
    out
}

/// How a tape's records ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TapeEnd {
    /// At the end of the file, after a whole frame.
    Clean,
    /// Inside a frame cut short at byte `at`: a writer that was killed.
    Truncated {
        /// Offset of the incomplete frame.
        at: u64,
    },
}

/// Reads a tape: the header at once, then the records one by one.
pub struct TapeReader<R: Read> {
    input: R,
    offset: u64,
    index: u64,
    /// The header.
    pub header: TapeHeader,
    end: Option<TapeEnd>,
}

enum Frame {
    Whole(Vec<u8>),
    Eof,
    Cut,
}

/// Reads up to `buf.len()` bytes; fewer only at the end of the input.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

impl<R: Read> TapeReader<R> {
    /// Opens a tape: checks its magic and versions and reads its header.
    pub fn new(mut input: R) -> Result<Self, TapeError> {
        let mut pre = [0u8; 12];
        let n = read_full(&mut input, &mut pre)?;
        if n < 8 || pre[..8] != TAPE_MAGIC {
            return Err(TapeError::NotATape);
        }
        if n < 12 {
            return Err(TapeError::TruncatedHeader { at: n as u64 });
        }
        let version = u16::from_le_bytes([pre[8], pre[9]]);
        if version != TAPE_VERSION {
            return Err(TapeError::TapeVersion { found: version });
        }
        let schema = u16::from_le_bytes([pre[10], pre[11]]);
        if schema != SCHEMA_VERSION {
            return Err(TapeError::Schema { found: schema });
        }
        let mut reader = TapeReader {
            input,
            offset: 12,
            index: 0,
            header: TapeHeader {
                build: String::new(),
                job: String::new(),
                rate_hz: 0.0,
                substeps: 0,
                settle_s: 0.0,
                watchdog_s: 0.0,
                world: TapeWorld {
                    scenario_name: String::new(),
                    scenario_toml: String::new(),
                    vehicle_toml: String::new(),
                    tables: Vec::new(),
                    heightmap: None,
                    sensors_preset: None,
                },
                fleet_vehicles: Vec::new(),
            },
            end: None,
        };
        let at = reader.offset;
        reader.header = match reader.frame()? {
            Frame::Whole(body) => reader.decode(&body, at)?,
            Frame::Eof | Frame::Cut => return Err(TapeError::TruncatedHeader { at }),
        };
        Ok(reader)
    }

    fn decode<T: for<'de> Deserialize<'de>>(&self, body: &[u8], at: u64) -> Result<T, TapeError> {
        postcard::from_bytes(body).map_err(|e| TapeError::Corrupt {
            index: self.index,
            at,
            why: format!("cannot decode: {e}"),
        })
    }

    fn frame(&mut self) -> Result<Frame, TapeError> {
        let at = self.offset;
        let mut len = [0u8; 4];
        match read_full(&mut self.input, &mut len)? {
            0 => return Ok(Frame::Eof),
            4 => {}
            _ => return Ok(Frame::Cut),
        }
        let n = u32::from_le_bytes(len);
        if n > MAX_FRAME_BYTES {
            return Err(TapeError::Corrupt {
                index: self.index,
                at,
                why: format!("length {n} beyond {MAX_FRAME_BYTES}"),
            });
        }
        let mut body = vec![0u8; n as usize + 4];
        if read_full(&mut self.input, &mut body)? < body.len() {
            return Ok(Frame::Cut);
        }
        let crc = body.split_off(n as usize);
        let want = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        if crc32fast::hash(&body) != want {
            return Err(TapeError::Corrupt {
                index: self.index,
                at,
                why: "checksum mismatch".into(),
            });
        }
        self.offset += 8 + u64::from(n);
        self.index += 1;
        Ok(Frame::Whole(body))
    }

    /// The next record; `None` at the end (see [`TapeReader::end`] for how it ended).
    pub fn next_record(&mut self) -> Result<Option<TapeRecord>, TapeError> {
        if self.end.is_some() {
            return Ok(None);
        }
        let at = self.offset;
        match self.frame()? {
            Frame::Whole(body) => self.decode(&body, at).map(Some),
            Frame::Eof => {
                self.end = Some(TapeEnd::Clean);
                Ok(None)
            }
            Frame::Cut => {
                self.end = Some(TapeEnd::Truncated { at });
                Ok(None)
            }
        }
    }

    /// How the records ended, once [`TapeReader::next_record`] has returned `None`.
    pub fn end(&self) -> Option<TapeEnd> {
        self.end
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    fn header() -> TapeHeader {
        TapeHeader {
            build: "test".into(),
            job: "run".into(),
            rate_hz: 1000.0,
            substeps: 1,
            settle_s: 2.0,
            watchdog_s: 0.1,
            world: TapeWorld {
                scenario_name: "s.toml".into(),
                scenario_toml: "duration_s = 1.0\n".into(),
                vehicle_toml: "name = \"v\"\n".into(),
                tables: vec![],
                heightmap: None,
                sensors_preset: None,
            },
            fleet_vehicles: Vec::new(),
        }
    }

    fn tape() -> Vec<u8> {
        let mut t = preamble(&header());
        for tick in 0..5 {
            t.extend(frame(&TapeRecord::Progress { tick }));
        }
        t.extend(frame(&TapeRecord::End { tick: 5 }));
        t
    }

    fn records(bytes: &[u8]) -> Result<(Vec<TapeRecord>, Option<TapeEnd>), TapeError> {
        let mut r = TapeReader::new(bytes)?;
        let mut out = Vec::new();
        while let Some(rec) = r.next_record()? {
            out.push(rec);
        }
        Ok((out, r.end()))
    }

    #[test]
    fn a_tape_reads_back_as_written() {
        let t = tape();
        let r = TapeReader::new(&t[..]).unwrap();
        assert_eq!(r.header, header());
        let (recs, end) = records(&t).unwrap();
        assert_eq!(recs.len(), 6);
        assert_eq!(recs[5], TapeRecord::End { tick: 5 });
        assert_eq!(end, Some(TapeEnd::Clean));
    }

    /// Every single flipped byte is an error or (in the last frame's length, which then
    /// reaches past the end) a truncation; never a silently different record.
    #[test]
    fn a_flipped_byte_anywhere_is_caught() {
        let t = tape();
        let clean = records(&t).unwrap().0;
        for i in 0..t.len() {
            let mut bad = t.clone();
            bad[i] ^= 0x10;
            match records(&bad) {
                Err(_) => {}
                Ok((recs, end)) => {
                    assert!(
                        matches!(end, Some(TapeEnd::Truncated { .. })),
                        "byte {i}: read as clean"
                    );
                    assert!(clean.starts_with(&recs), "byte {i}: a record changed");
                }
            }
        }
    }

    #[test]
    fn a_cut_tape_keeps_its_whole_records() {
        let t = tape();
        let cut = &t[..t.len() - 3];
        let (recs, end) = records(cut).unwrap();
        assert_eq!(recs.len(), 5);
        assert!(matches!(end, Some(TapeEnd::Truncated { .. })));
        let short = &t[..20];
        assert!(matches!(
            TapeReader::new(short),
            Err(TapeError::TruncatedHeader { .. })
        ));
    }

    #[test]
    fn other_versions_are_named() {
        let mut t = tape();
        t[10] = t[10].wrapping_add(1);
        assert!(matches!(
            TapeReader::new(&t[..]),
            Err(TapeError::Schema { .. })
        ));
        let mut t = tape();
        t[8] = 9;
        assert!(matches!(
            TapeReader::new(&t[..]),
            Err(TapeError::TapeVersion { found: 9 })
        ));
        assert!(matches!(
            TapeReader::new(&b"not a tape at all"[..]),
            Err(TapeError::NotATape)
        ));
    }
}
