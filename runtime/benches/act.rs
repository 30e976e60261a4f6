//! `act` (streamed, cached), `set_preference` and a naive triple-loop baseline for the paper's network
//! sizes. Run: `cargo bench -p pgmorl-runtime --bench act`. Figures go to BENCHMARKS.md.
//!
//! The file for each size: 3 families of 4 anchors, m = 2, synthetic parameters (seed 42).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use pgmorl_format::layout::{bias_index, weight_index};
use pgmorl_format::synthetic::Synthetic;
use pgmorl_format::{AlignedBytes, Architecture, FamilyFile};
use pgmorl_runtime::{Runtime, activation};

const SIZES: [(&str, u16, u16); 4] = [
    ("hopper_11-64-64-3", 11, 3),
    ("walker_17-64-64-6", 17, 6),
    ("ant_27-64-64-8", 27, 8),
    ("humanoid_376-64-64-17", 376, 17),
];

/// The textbook loop: row-major weights, one output at a time, same tanh and normalisation.
/// One layer as the textbook stores it: `k × n` row-major weights.
struct NaiveLayer {
    n: usize,
    k: usize,
    w: Vec<f32>,
    b: Vec<f32>,
    tanh: bool,
}

struct Naive {
    layers: Vec<NaiveLayer>,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
}

impl Naive {
    fn from_record(arch: &Architecture, record: &[f32]) -> Self {
        let d = arch.input();
        let mut offset = 2 * d;
        let mut layers = Vec::new();
        for ((n, k), l) in arch.shapes().zip(arch.layers()) {
            let p = &record[offset..offset + n * k + k];
            let mut w = vec![0.0; n * k];
            for r in 0..k {
                for c in 0..n {
                    w[r * n + c] = p[weight_index(n, k, r, c)];
                }
            }
            let b = (0..k).map(|r| p[bias_index(n, k, r)]).collect();
            layers.push(NaiveLayer { n, k, w, b, tanh: l.activation == pgmorl_format::Activation::Tanh });
            offset += n * k + k;
        }
        Self { layers, mean: record[..d].to_vec(), inv_std: record[d..2 * d].to_vec() }
    }

    fn act(&self, obs: &[f32], x: &mut Vec<f32>, y: &mut Vec<f32>, out: &mut [f32]) {
        x.clear();
        x.extend(obs.iter().zip(&self.mean).zip(&self.inv_std).map(|((o, m), s)| ((o - m) * s).clamp(-10.0, 10.0)));
        for NaiveLayer { n, k, w, b, tanh } in &self.layers {
            y.clear();
            for r in 0..*k {
                let mut s = b[r];
                for c in 0..*n {
                    s += w[r * n + c] * x[c];
                }
                y.push(if *tanh { activation::tanh(s) } else { s });
            }
            std::mem::swap(x, y);
        }
        for (o, v) in out.iter_mut().zip(x.iter()) {
            *o = v.clamp(-1.0, 1.0);
        }
    }
}

fn bench(c: &mut Criterion) {
    for (name, obs, act) in SIZES {
        let s = Synthetic {
            env: "bench",
            num_objectives: 2,
            architecture: Architecture::tanh_mlp(obs, &[64, 64], act).unwrap(),
            families: 3,
            anchors_per_family: 4,
            seed: 42,
        };
        let bytes = AlignedBytes::new(&s.encode().unwrap());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let o: Vec<f32> = (0..obs as usize).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut a = vec![0.0; act as usize];
        // The ray through a point inside family 1's first segment, so `act` blends two anchors.
        let fam = file.family(1).unwrap();
        let (f0, f1) = (fam.anchor(0).unwrap().objectives, fam.anchor(1).unwrap().objectives);
        let sc = file.objective_scale();
        let pref = [(0.3 * f0[0] + 0.7 * f1[0]) / sc[0], (0.3 * f0[1] + 0.7 * f1[1]) / sc[1]];

        let mut streamed = Runtime::<376>::streamed(file).unwrap();
        streamed.set_preference(&pref).unwrap();
        assert_eq!(streamed.selection().coords.iter().filter(|c| **c != 0.0).count(), 2, "bench an interpolated point");
        c.bench_function(&format!("act_streamed/{name}"), |b| b.iter(|| streamed.act(black_box(&o), &mut a).unwrap()));

        let mut cache = vec![0.0; file.record_len()];
        let mut cached = Runtime::<376>::cached(file, &mut cache).unwrap();
        cached.set_preference(&pref).unwrap();
        c.bench_function(&format!("act_cached/{name}"), |b| b.iter(|| cached.act(black_box(&o), &mut a).unwrap()));

        let naive = Naive::from_record(&s.architecture, cached.cached_record().unwrap());
        let (mut x, mut y) = (Vec::with_capacity(512), Vec::with_capacity(512));
        c.bench_function(&format!("act_naive/{name}"), |b| b.iter(|| naive.act(black_box(&o), &mut x, &mut y, &mut a)));

        let mut i = 0u32;
        c.bench_function(&format!("set_preference_streamed/{name}"), |b| {
            b.iter(|| {
                i = i.wrapping_add(1);
                let w = (i % 97) as f32 / 97.0;
                streamed.set_preference(black_box(&[w, 1.0 - w])).unwrap();
            })
        });
        c.bench_function(&format!("set_preference_cached/{name}"), |b| {
            b.iter(|| {
                i = i.wrapping_add(1);
                let w = (i % 97) as f32 / 97.0;
                cached.set_preference(black_box(&[w, 1.0 - w])).unwrap();
            })
        });
        drop(cached);

        // RAM the runtime needs: the struct sized for this network (W = widest layer), plus the cache.
        let w_needed = s.architecture.max_width();
        let runtime_bytes = match w_needed {
            64 => std::mem::size_of::<Runtime<'_, '_, 64>>(),
            _ => std::mem::size_of::<Runtime<'_, '_, 376>>(),
        };
        println!(
            "ram/{name}: W={w_needed} streamed {runtime_bytes} B, cached {} B (runtime + {} B cache), file {} B",
            runtime_bytes + 4 * file.record_len(),
            4 * file.record_len(),
            file.len()
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
