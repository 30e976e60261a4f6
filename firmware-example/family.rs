// The family files and traces the controller embeds, shared by `build.rs` and the host test that
// checks the firmware's actions (`include!`d by both), so the two always use the same bytes.
//
// The controller runs two files: a trained one (committed, made by `scripts/firmware-family`:
// the policy families of a `pgmorl train` run on Hopper, from `pgmorl analyze` and `pgmorl export`,
// with an observation trace recorded from an episode it ran)
// and a synthetic Ant-sized one (three families of four anchors: richer geometry, a bigger network).
// `PGMORL_FAMILY_FILE=path` (and `PGMORL_TRACE=path`, a CSV of observations) replace the trained one.

/// The committed trained file, relative to the firmware example's directory.
pub const TRAINED_FILE: &str = "families/hopper.pgmf";
/// Its observation trace.
pub const TRAINED_TRACE: &str = "traces/hopper-obs.csv";
/// The synthetic file's observation trace.
pub const SYNTHETIC_TRACE: &str = "traces/ant-obs.csv";

/// The trained file's bytes and its trace's path: `PGMORL_FAMILY_FILE` / `PGMORL_TRACE` if set, else
/// the committed ones under `dir` (the firmware example's directory).
pub fn trained(dir: &std::path::Path) -> (Vec<u8>, std::path::PathBuf) {
    let file = std::env::var_os("PGMORL_FAMILY_FILE").map_or_else(|| dir.join(TRAINED_FILE), Into::into);
    let trace = std::env::var_os("PGMORL_TRACE").map_or_else(|| dir.join(TRAINED_TRACE), Into::into);
    let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("family file {}: {e}", file.display()));
    (bytes, trace)
}

/// The synthetic file: an Ant-sized policy set, 2 objectives, 3 families of 4 anchors.
pub fn synthetic_file() -> Vec<u8> {
    pgmorl_format::synthetic::Synthetic {
        env: "ant",
        num_objectives: 2,
        architecture: pgmorl_format::Architecture::tanh_mlp(27, &[64, 64], 8).unwrap(),
        families: 3,
        anchors_per_family: 4,
        seed: 2020,
    }
    .encode()
    .unwrap()
}

/// The benchmark's files: the paper's network sizes, one family of two anchors each.
pub fn bench_files() -> Vec<(&'static str, Vec<u8>)> {
    [("hopper", 11u16, 3u16), ("walker2d", 17, 6), ("ant", 27, 8), ("humanoid", 376, 17)]
        .into_iter()
        .map(|(name, obs, act)| {
            let s = pgmorl_format::synthetic::Synthetic {
                env: name,
                num_objectives: 2,
                architecture: pgmorl_format::Architecture::tanh_mlp(obs, &[64, 64], act).unwrap(),
                families: 1,
                anchors_per_family: 2,
                seed: 7,
            };
            (name, s.encode().unwrap())
        })
        .collect()
}

/// Parses an observation trace (CSV, one observation per line, `#` comments).
pub fn parse_trace(csv: &str) -> Vec<Vec<f32>> {
    csv.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split(',').map(|v| v.trim().parse::<f32>().unwrap()).collect())
        .collect()
}

/// Reads and parses a trace file.
pub fn read_trace(path: &std::path::Path) -> Vec<Vec<f32>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("trace {}: {e}", path.display()));
    let trace = parse_trace(&text);
    assert!(!trace.is_empty(), "trace {} has no observations", path.display());
    trace
}
