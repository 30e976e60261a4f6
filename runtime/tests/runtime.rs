//! Runtime behaviour: outputs against an f64 reference MLP, selection rules, exactness at anchors,
//! agreement of the two modes, and typed errors that leave the state unchanged.

use pgmorl_format::layout::{bias_index, weight_index};
use pgmorl_format::synthetic::Synthetic;
use pgmorl_format::*;
use pgmorl_runtime::{Error, Runtime};

/// The paper's network sizes (obs → 64 → 64 → act).
const SIZES: [(u16, u16); 5] = [(11, 3), (17, 6), (27, 8), (376, 17), (8, 2)];

fn synthetic(m: usize, obs: u16, act: u16, families: usize, anchors: usize) -> Synthetic {
    Synthetic {
        env: "test",
        num_objectives: m,
        architecture: Architecture::tanh_mlp(obs, &[64, 64], act).unwrap(),
        families,
        anchors_per_family: anchors,
        seed: 42,
    }
}

/// Plain f64 evaluation of the policy given by `record`, written independently of the runtime:
/// row-major reads through the layout's index functions and the exact tanh.
fn reference(file: &FamilyFile<'_>, record: &[f64], obs: &[f32]) -> Vec<f64> {
    let arch = file.architecture();
    let d = arch.input();
    let clip = file.shape().obs_clip as f64;
    let mut x: Vec<f64> = (0..d).map(|i| ((obs[i] as f64 - record[i]) * record[d + i]).clamp(-clip, clip)).collect();
    let mut offset = 2 * d;
    for ((n, k), layer) in arch.shapes().zip(arch.layers()) {
        let p = &record[offset..offset + n * k + k];
        x = (0..k)
            .map(|r| {
                let s: f64 = p[bias_index(n, k, r)] + (0..n).map(|c| p[weight_index(n, k, r, c)] * x[c]).sum::<f64>();
                match layer.activation {
                    Activation::Tanh => s.tanh(),
                    Activation::Relu => s.max(0.0),
                    Activation::Identity => s,
                }
            })
            .collect();
        offset += n * k + k;
    }
    let (lo, hi) = (file.action_low(), file.action_high());
    x.iter()
        .enumerate()
        .map(|(j, &y)| {
            let y = y.clamp(-1.0, 1.0);
            (lo[j] as f64 + hi[j] as f64) / 2.0 + y * (hi[j] as f64 - lo[j] as f64) / 2.0
        })
        .collect()
}

/// The blended record of a selection, in f64.
fn blended(file: &FamilyFile<'_>, rt_sel: &pgmorl_runtime::Selection) -> Vec<f64> {
    let mut out = vec![0.0f64; file.record_len()];
    for (&a, &c) in rt_sel.anchors.iter().zip(&rt_sel.coords) {
        let rec = file.anchor(a as usize).unwrap().record;
        for (o, &r) in out.iter_mut().zip(rec) {
            *o += c as f64 * r as f64;
        }
    }
    out
}

fn obs_for(d: usize, t: usize) -> Vec<f32> {
    (0..d).map(|i| ((i * 7 + t * 13) % 17) as f32 * 0.3 - 2.4).collect()
}

fn close(a: f32, b: f64, rel: f64) -> bool {
    (a as f64 - b).abs() <= rel * b.abs().max(1.0)
}

#[test]
fn actions_match_an_f64_reference_mlp_for_every_paper_size() {
    for (obs, act) in SIZES {
        for m in [2, 3] {
            let s = synthetic(m, obs, act, 2, 3);
            let bytes = AlignedBytes::new(&s.encode().unwrap());
            let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
            let mut cache = vec![0.0; file.record_len()];
            let mut streamed = Runtime::<376>::streamed(file).unwrap();
            let mut cached = Runtime::<376>::cached(file, &mut cache).unwrap();
            for pref in [[1.0, 0.0, 0.0], [0.3, 0.7, 0.2], [0.5, 0.5, 0.5], [0.0, 1.0, 0.4]] {
                let sel = streamed.set_preference(&pref[..m]).unwrap().clone();
                assert_eq!(cached.set_preference(&pref[..m]).unwrap(), &sel);
                let record = blended(&file, &sel);
                for t in 0..3 {
                    let o = obs_for(obs as usize, t);
                    let want = reference(&file, &record, &o);
                    let (mut a, mut b) = (vec![0.0; act as usize], vec![0.0; act as usize]);
                    streamed.act(&o, &mut a).unwrap();
                    cached.act(&o, &mut b).unwrap();
                    for j in 0..act as usize {
                        assert!(close(a[j], want[j], 1e-5), "streamed {obs}->{act} m={m}: {} vs {}", a[j], want[j]);
                        assert!(close(b[j], want[j], 1e-5), "cached {obs}->{act} m={m}: {} vs {}", b[j], want[j]);
                        assert!(close(a[j], b[j] as f64, 1e-6), "modes disagree: {} vs {}", a[j], b[j]);
                    }
                }
            }
        }
    }
}

#[test]
fn at_an_anchor_the_parameters_are_that_anchors_exactly() {
    for m in [2, 3] {
        let s = synthetic(m, 11, 3, 2, 3);
        let bytes = AlignedBytes::new(&s.encode().unwrap());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let mut cache = vec![0.0; file.record_len()];
        let mut rt = Runtime::<64>::cached(file, &mut cache).unwrap();
        for a in 0..file.num_anchors() {
            let anchor = file.anchor(a).unwrap();
            // The target query at an anchor's own objectives, and the preference ray through it.
            let sel = rt.set_target(anchor.objectives).unwrap();
            let hit: Vec<_> = sel.anchors.iter().zip(&sel.coords).filter(|(_, c)| **c != 0.0).collect();
            assert_eq!(hit, vec![(&(a as u16), &1.0)], "target at anchor {a}");
            assert_eq!(rt.cached_record().unwrap(), anchor.record);
            let ray: Vec<f32> = (0..m)
                .map(|j| (anchor.objectives[j] - file.reference_point()[j]) / file.objective_scale()[j])
                .collect();
            let sel = rt.set_preference(&ray).unwrap();
            assert!(sel.coords.contains(&1.0), "ray through anchor {a}: {sel:?}");
            assert_eq!(rt.cached_record().unwrap(), anchor.record, "ray through anchor {a}");
        }
    }
}

#[test]
fn a_preference_between_two_anchors_interpolates() {
    let s = synthetic(2, 11, 3, 1, 2);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<64>::streamed(file).unwrap();
    let (a0, a1) = (file.anchor(0).unwrap().objectives, file.anchor(1).unwrap().objectives);
    let z = |f: &[f32]| [f[0] / file.objective_scale()[0], f[1] / file.objective_scale()[1]];
    let (z0, z1) = (z(a0), z(a1));
    // The ray through the midpoint of the segment in scaled space lands on it with λ = (½, ½).
    let mid = [(z0[0] + z1[0]) / 2.0, (z0[1] + z1[1]) / 2.0];
    let sel = rt.set_preference(&mid).unwrap();
    assert_eq!(sel.simplex, Some(0));
    assert!((sel.coords[0] - 0.5).abs() < 1e-5 && (sel.coords[1] - 0.5).abs() < 1e-5, "{sel:?}");
    assert!(sel.distance < 1e-5);
    for j in 0..2 {
        assert!((sel.objectives[j] - (a0[j] + a1[j]) / 2.0).abs() < 1e-3 * a0[j].abs().max(1.0));
    }
    // Moving the preference moves the point monotonically along the segment.
    let mut last = -1.0;
    for i in 0..=10 {
        let t = i as f32 / 10.0;
        let w = [z0[0] * (1.0 - t) + z1[0] * t, z0[1] * (1.0 - t) + z1[1] * t];
        let sel = rt.set_preference(&w).unwrap();
        let lambda1 = sel.coords[1];
        assert!(lambda1 >= last - 1e-6 && (lambda1 - t).abs() < 1e-4, "t={t}: {sel:?}");
        last = lambda1;
    }
}

#[test]
fn a_ray_through_a_gap_between_families_takes_the_nearest_point() {
    // Two families with a gap in angle between them (Synthetic leaves 5% of each sector empty).
    let s = synthetic(2, 11, 3, 2, 2);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<64>::streamed(file).unwrap();
    let end0 = file.family(0).unwrap().anchor(1).unwrap().objectives;
    let start1 = file.family(1).unwrap().anchor(0).unwrap().objectives;
    let z = |f: &[f32]| [f[0] / file.objective_scale()[0], f[1] / file.objective_scale()[1]];
    let (a, b) = (z(end0), z(start1));
    // Just beside family 0's end, inside the gap: the nearest candidate is family 0's end anchor.
    let w = [a[0] * 0.9 + b[0] * 0.1, a[1] * 0.9 + b[1] * 0.1];
    let sel = rt.set_preference(&w).unwrap().clone();
    assert!(sel.distance > 1e-4, "the ray should miss: {sel:?}");
    assert_eq!(sel.family, 0);
    assert_eq!(sel.coords.iter().copied().fold(0.0, f32::max), 1.0);
    let w = [a[0] * 0.1 + b[0] * 0.9, a[1] * 0.1 + b[1] * 0.9];
    assert_eq!(rt.set_preference(&w).unwrap().family, 1);
}

#[test]
fn where_two_families_meet_the_ray_the_farther_one_wins() {
    // Family 0 lies on the unit quarter circle, family 1 on a circle of radius 2 over the same angles:
    // every ray meets both, and the dominating family (farther along the ray) must win.
    let arch = Architecture::tanh_mlp(2, &[4], 1).unwrap();
    let anchor = |r: f32, angle: f32| AnchorData {
        objectives: vec![r * angle.cos(), r * angle.sin()],
        weight: vec![0.5, 0.5],
        obs_mean: vec![0.0; 2],
        obs_inv_std: vec![1.0; 2],
        params: vec![r; arch.param_count()],
    };
    let fam = |r| FamilyData {
        anchors: vec![anchor(r, 0.1), anchor(r, 0.8), anchor(r, 1.5)],
        simplices: vec![vec![0, 1], vec![1, 2]],
    };
    let mut spec = FileSpec::new("nested", &["a", "b"], arch);
    spec.reference_point = Some(vec![0.0, 0.0]);
    spec.objective_scale = Some(vec![1.0, 1.0]);
    for order in [[1.0, 2.0], [2.0, 1.0]] {
        let bytes = AlignedBytes::new(&encode(&spec, &[fam(order[0]), fam(order[1])]).unwrap());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let mut rt = Runtime::<8>::streamed(file).unwrap();
        for w in [[1.0, 0.3], [0.5, 0.5], [0.2, 1.0]] {
            let sel = rt.set_preference(&w).unwrap();
            let outer = if order[0] == 2.0 { 0 } else { 1 };
            assert_eq!(sel.family, outer, "{w:?}: {sel:?}");
        }
    }
}

#[test]
fn three_objectives_interpolate_inside_a_triangle() {
    let s = synthetic(3, 11, 3, 1, 3);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<64>::streamed(file).unwrap();
    let fam = file.family(0).unwrap();
    let tri = fam.simplex(0).unwrap();
    let z: Vec<[f32; 3]> = tri
        .vertices()
        .iter()
        .map(|&v| {
            let o = fam.anchor(v as usize).unwrap().objectives;
            [o[0] / file.objective_scale()[0], o[1] / file.objective_scale()[1], o[2] / file.objective_scale()[2]]
        })
        .collect();
    let lam = [0.2f32, 0.3, 0.5];
    let w: Vec<f32> = (0..3).map(|j| (0..3).map(|k| lam[k] * z[k][j]).sum()).collect();
    let sel = rt.set_preference(&w).unwrap();
    assert_eq!((sel.family, sel.simplex), (0, Some(0)), "{sel:?}");
    for (c, l) in sel.coords.iter().zip(lam) {
        assert!((c - l).abs() < 1e-4, "{sel:?}");
    }
}

#[test]
fn bad_input_is_a_typed_error_and_changes_nothing() {
    let s = synthetic(2, 11, 3, 2, 3);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut cache = vec![0.0; file.record_len()];
    let mut rt = Runtime::<64>::cached(file, &mut cache).unwrap();
    rt.set_preference(&[0.2, 0.8]).unwrap();
    let before = rt.selection().clone();
    let record_before = rt.cached_record().unwrap().to_vec();
    assert_eq!(rt.set_preference(&[1.0]), Err(Error::PreferenceDim { expected: 2, got: 1 }));
    assert_eq!(rt.set_preference(&[f32::NAN, 1.0]), Err(Error::BadPreference { index: 0 }));
    assert_eq!(rt.set_preference(&[1.0, -0.5]), Err(Error::BadPreference { index: 1 }));
    assert_eq!(rt.set_preference(&[0.0, 0.0]), Err(Error::ZeroPreference));
    assert_eq!(rt.set_target(&[1.0, f32::INFINITY]), Err(Error::BadPreference { index: 1 }));
    assert_eq!(rt.selection(), &before);
    assert_eq!(rt.cached_record().unwrap(), &record_before[..]);
    let mut action = [0.0; 3];
    assert_eq!(rt.act(&[0.0; 10], &mut action), Err(Error::InputDim(11, 10)));
    assert_eq!(rt.act(&[0.0; 11], &mut [0.0; 2]), Err(Error::OutputDim(3, 2)));
    let mut obs = [0.0; 11];
    obs[4] = f32::NAN;
    assert_eq!(rt.act(&obs, &mut action), Err(Error::NonFiniteObservation { index: 4 }));
}

#[test]
fn capacities_are_checked_at_load() {
    let s = synthetic(2, 27, 8, 1, 2);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    assert_eq!(Runtime::<32>::streamed(file).err(), Some(Error::Capacity { needed: 64, capacity: 32 }));
    let mut short = vec![0.0; file.record_len() - 1];
    assert_eq!(
        Runtime::<64>::cached(file, &mut short).err(),
        Some(Error::CacheLen { expected: file.record_len(), got: file.record_len() - 1 })
    );
}

#[test]
fn single_anchor_families_are_points_of_the_front() {
    let s = synthetic(2, 11, 3, 3, 1);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<64>::streamed(file).unwrap();
    let seen: std::collections::BTreeSet<usize> = [[1.0, 0.05], [1.0, 1.0], [0.05, 1.0]]
        .iter()
        .map(|w| {
            let sel = rt.set_preference(w).unwrap();
            assert_eq!((sel.simplex, sel.coords.as_slice()), (None, &[1.0][..]));
            sel.family
        })
        .collect();
    assert_eq!(seen.len(), 3, "each preference should pick a different lone anchor");
}

#[test]
fn rays_across_a_front_meet_it_where_scaled_objectives_are_proportional_to_the_preference() {
    // One family: a chain of 6 anchors over most of the quarter circle, so rays between its end anchors
    // all cross it. At the chosen point the scaled objectives must be parallel to ω (Tchebycheff).
    for m in [2usize, 3] {
        let s = synthetic(m, 11, 3, 1, if m == 2 { 6 } else { 4 });
        let bytes = AlignedBytes::new(&s.encode().unwrap());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let mut rt = Runtime::<64>::streamed(file).unwrap();
        let fam = file.family(0).unwrap();
        let (sc, r) = (file.objective_scale(), file.reference_point());
        let z = |f: &[f32]| -> Vec<f64> { (0..m).map(|j| ((f[j] - r[j]) / sc[j]) as f64).collect() };
        let mut checked = 0;
        for i in 0..200u32 {
            // Preferences drawn inside the cone of the family's anchors: convex combinations of them.
            let mut w = vec![0.0f64; m];
            let mut total = 0.0;
            for k in 0..fam.num_anchors() {
                let c = ((i as usize * 7919 + k * 104729) % 1000) as f64 / 1000.0 + 0.01;
                total += c;
                for (wj, zj) in w.iter_mut().zip(z(fam.anchor(k).unwrap().objectives)) {
                    *wj += c * zj;
                }
            }
            let w: Vec<f32> = w.iter().map(|v| (v / total) as f32).collect();
            let sel = rt.set_preference(&w).unwrap().clone();
            if sel.distance > 1e-5 {
                // Only m = 3 can miss: a convex combination of all anchors may fall outside the
                // triangulated patch near its curved edge.
                assert_eq!(m, 3, "a ray inside a 2-objective chain must meet it: {w:?} {sel:?}");
                continue;
            }
            let p = z(&sel.objectives);
            let norm_w = w.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
            let norm_p = p.iter().map(|v| v * v).sum::<f64>().sqrt();
            for j in 0..m {
                let (a, b) = (p[j] / norm_p, w[j] as f64 / norm_w);
                assert!((a - b).abs() < 1e-4, "m={m} {w:?}: point {p:?} not along the ray");
            }
            assert!(sel.coords.iter().all(|&c| (0.0..=1.0).contains(&c)));
            checked += 1;
        }
        assert!(checked > 100, "m={m}: only {checked} rays met the front");
    }
}

#[test]
fn public_types_can_cross_threads() {
    // A controller may live in an RTOS task or an interrupt-safe static; these are plain data.
    fn send_sync<T: Send + Sync>() {}
    send_sync::<FamilyFile<'static>>();
    send_sync::<Runtime<'static, 'static, 64>>();
    send_sync::<pgmorl_runtime::Selection>();
    send_sync::<Error>();
    send_sync::<FormatError>();
}
