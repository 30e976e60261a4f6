//! `--device`: the PPO updates on a GPU. Where libtorch sees no CUDA device (this project's CI),
//! asking for one is a clear error before any work; where it sees one, MOPG on the GPU agrees with
//! MOPG on the CPU within a stated tolerance (CUDA's reductions are not bit-reproducible).

use std::process::Command;

use pgmorl_trainer::evolution::{Algo, TrainConfig, Trainer};
use pgmorl_trainer::mopg::{self, MopgConfig};
use pgmorl_trainer::testing::PointMass;
use pgmorl_trainer::{EnvMaker, Policy, TrainerError, Weight};

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("pgmorl-device-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_device_that_is_not_there_is_a_clear_error() {
    let bad = MopgConfig { device: "gpu".into(), ..MopgConfig::default() };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("device") && err.contains("cuda:N"), "{err}");
    let cuda = MopgConfig { device: "cuda:7".into(), ..MopgConfig::default() };
    cuda.validate().unwrap();
    if tch::Cuda::device_count() > 7 {
        return;
    }
    let Err(TrainerError::Device { device, reason }) = cuda.torch_device() else { panic!("cuda:7 accepted") };
    assert_eq!(device, "cuda:7");
    assert!(reason.contains("CUDA device"), "{reason}");
    // Refused when the run is created, not at its first update.
    let mut config = TrainConfig::for_env("point-mass");
    config.mopg.device = "cuda:7".into();
    let maker: &EnvMaker = &PointMass::boxed;
    let dir = scratch("refused");
    assert!(matches!(
        Trainer::create(&dir, "point-mass", Algo::Pgmorl, 0, config, maker),
        Err(TrainerError::Device { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pgmorl_train_with_a_missing_gpu_exits_2_with_one_line() {
    if tch::Cuda::is_available() {
        eprintln!("SKIPPED: this machine has a CUDA device");
        return;
    }
    let dir = scratch("cli");
    let out = Command::new(env!("CARGO_BIN_EXE_pgmorl"))
        .args(["train", "--env", "point-mass", "--out", dir.to_str().unwrap(), "--device", "cuda"])
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("device cuda") && err.contains("no CUDA device"), "{err}");
    assert!(!dir.join("checkpoint.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mopg_on_a_gpu_agrees_with_mopg_on_the_cpu() {
    if !tch::Cuda::is_available() {
        eprintln!("SKIPPED: libtorch sees no CUDA device; the CPU/GPU agreement is not checked here");
        return;
    }
    let maker: &EnvMaker = &PointMass::boxed;
    let cpu = TrainConfig::for_env("point-mass").mopg;
    let gpu = MopgConfig { device: "cuda".into(), ..cpu.clone() };
    let start = Policy::new(4, 2, 2, &[16, 16], &[16, 16], 3).unwrap();
    let weight = Weight::new(&[0.5, 0.5]).unwrap();
    let (mut a, mut b) = (start.clone(), start);
    let ra = mopg::run(&mut a, &weight, 3, &cpu, 1, maker).unwrap();
    let rb = mopg::run(&mut b, &weight, 3, &gpu, 1, maker).unwrap();
    // Stated tolerance: parameters within 1e-3 (absolute, they are O(1)) after three iterations
    // of 16 minibatch steps; objectives within 1 % of their range.
    let (pa, pb) = (a.flat_params().unwrap(), b.flat_params().unwrap());
    let worst = pa.iter().zip(&pb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 1e-3, "largest parameter difference {worst}");
    for (x, y) in ra.objectives_after.iter().zip(&rb.objectives_after) {
        assert!((x - y).abs() <= 0.01 * x.abs().max(1.0), "objectives {ra:?} vs {rb:?}");
    }
}
