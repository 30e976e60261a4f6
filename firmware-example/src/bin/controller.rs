//! The controller: for each embedded family file (a trained one, then a synthetic one), parse it
//! (checksum verified on the target), then run its observation trace through `act` for several
//! preferences — switching preference in the middle of the trace, landing on a family boundary, and
//! a target query — in both runtime modes, printing every selection and action as exact hex bits.
//!
//! Output lines (all values are f32 bits in hex): `file <trained|synthetic> <env> <crc> <families>
//! <anchors>`, `select <segment> <family> <simplex|-> <coords…>`, `act <segment> <step>
//! <streamed|cached> <action…>`, and `done` or `error: <reason>`.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use pgmorl_firmware_example::{Bits, embed, exit, sizes};
use pgmorl_runtime::{Error, FamilyFile, FormatError, Runtime, Selection};

mod schedule {
    include!("../../schedule.rs");
}

/// Widest layer the firmware accepts (checked against the file at load).
const W: usize = 64;

static mut CACHE: [f32; sizes::CONTROLLER_RECORD_LEN] = [0.0; sizes::CONTROLLER_RECORD_LEN];

/// Why the controller stopped; printed with `Debug` as `error: …`.
#[derive(Debug)]
#[allow(dead_code)] // the payloads are read through `Debug`
enum Failure {
    File(FormatError),
    Runtime(Error),
}
impl From<FormatError> for Failure {
    fn from(e: FormatError) -> Self {
        Self::File(e)
    }
}
impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Self::Runtime(e)
    }
}

#[entry]
fn main() -> ! {
    // SAFETY: `main` runs once, nothing else (no interrupt handler) touches CACHE, and this is the only
    // reference ever made to it.
    let cache: &'static mut [f32] = unsafe { &mut *core::ptr::addr_of_mut!(CACHE) };
    match run(cache) {
        Ok(()) => {
            hprintln!("done");
            exit(true)
        }
        Err(e) => {
            hprintln!("error: {:?}", e);
            exit(false)
        }
    }
}

fn report(segment: usize, sel: &Selection) {
    match sel.simplex {
        Some(s) => hprintln!("select {} {} {} {}", segment, sel.family, s, Bits(&sel.coords)),
        None => hprintln!("select {} {} - {}", segment, sel.family, Bits(&sel.coords)),
    }
}

fn run(cache: &'static mut [f32]) -> Result<(), Failure> {
    let files: [(&str, &'static [u8], &'static [u8], usize); 2] = [
        ("trained", embed!("trained.pgmf"), embed!("trace_trained.bin"), sizes::TRAINED_STEPS),
        ("synthetic", embed!("synthetic.pgmf"), embed!("trace_synthetic.bin"), sizes::SYNTHETIC_STEPS),
    ];
    for (label, bytes, trace, steps) in files {
        run_file(label, bytes, trace, steps, cache)?;
    }
    Ok(())
}

/// Replays the schedule over one file's trace, in both modes.
fn run_file(label: &str, bytes: &'static [u8], trace: &[u8], steps: usize, cache: &mut [f32]) -> Result<(), Failure> {
    let file = FamilyFile::parse(bytes)?;
    let crc = u32::from_le_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    hprintln!("file {} {} {:08x} {} {}", label, file.env(), crc, file.num_families(), file.num_anchors());
    let m = file.num_objectives();

    let mut streamed = Runtime::<W>::streamed(file)?;
    let mut cached = Runtime::<W>::cached(file, &mut cache[..file.record_len()])?;
    let mut obs = [0.0f32; sizes::MAX_OBS_DIM];
    let obs = &mut obs[..file.obs_dim()];
    let mut action = [0.0f32; 32];
    let action = &mut action[..file.act_dim()];

    for segment in 0..schedule::SEGMENTS {
        for step in 0..steps {
            match schedule::query(&file, segment, step, steps) {
                Some(schedule::Query::Preference(w)) => {
                    report(segment, streamed.set_preference(&w[..m])?);
                    cached.set_preference(&w[..m])?;
                }
                Some(schedule::Query::Target(t)) => {
                    report(segment, streamed.set_target(&t[..m])?);
                    cached.set_target(&t[..m])?;
                }
                None => {}
            }
            let row = &trace[step * 4 * obs.len()..(step + 1) * 4 * obs.len()];
            for (o, b) in obs.iter_mut().zip(row.chunks_exact(4)) {
                *o = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
            streamed.act(obs, action)?;
            hprintln!("act {} {} streamed {}", segment, step, Bits(action));
            cached.act(obs, action)?;
            hprintln!("act {} {} cached {}", segment, step, Bits(action));
        }
    }
    Ok(())
}
