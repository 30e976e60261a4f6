// The family files the firmware embeds, shared by `build.rs` and the host test that checks the
// firmware's actions (`include!`d by both), so the two always build the same bytes.
//
// Synthetic until the trainer exists: `PGMORL_FAMILY_FILE=path` embeds any exported file instead.

/// The controller's file: an Ant-sized policy set, 2 objectives, 3 families of 4 anchors.
pub fn controller_file() -> Vec<u8> {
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

/// Parses the committed observation trace (`traces/ant-obs.csv`): one observation per line.
pub fn parse_trace(csv: &str) -> Vec<Vec<f32>> {
    csv.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split(',').map(|v| v.trim().parse::<f32>().unwrap()).collect())
        .collect()
}
