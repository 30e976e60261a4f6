// The controller's preference schedule, shared by the firmware (`src/bin/controller.rs`) and the host
// test that replays it (`include!`d by both, no_std and allocation-free).
//
// Segment 0 switches from a speed-heavy to an energy-heavy preference halfway through the trace;
// segment 1 lands exactly on the last anchor of family 0 (a family boundary); segment 2 points into the
// gap between families 0 and 1; segment 3 is the target query at the midpoint of family 0's first
// segment.

/// Number of segments the trace is replayed for.
pub const SEGMENTS: usize = 4;

/// What one segment asks of the runtime at a given step, if anything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Query {
    /// `set_preference` with these weights (first m values used).
    Preference([f32; 8]),
    /// `set_target` with these objectives (first m values used).
    Target([f32; 8]),
}

/// The preference that selects anchor `index` exactly: the ray through its scaled objectives.
fn ray_through(file: &pgmorl_format::FamilyFile<'_>, index: usize) -> [f32; 8] {
    let mut out = [0.0f32; 8];
    if let Some(a) = file.anchor(index) {
        for (j, o) in out.iter_mut().enumerate().take(file.num_objectives()) {
            *o = (a.objectives[j] - file.reference_point()[j]) / file.objective_scale()[j];
        }
    }
    out
}

/// The query to issue before `step` of `segment` (of a trace of `steps` observations), if any.
pub fn query(file: &pgmorl_format::FamilyFile<'_>, segment: usize, step: usize, steps: usize) -> Option<Query> {
    let m = file.num_objectives();
    let family0 = file.family(0).map_or(1, |f| f.num_anchors());
    match (segment, step) {
        (0, 0) => {
            let mut w = [0.2f32; 8];
            w[0] = 0.8;
            Some(Query::Preference(w))
        }
        (0, s) if s == steps / 2 => {
            let mut w = [0.8f32; 8];
            w[0] = 0.2;
            Some(Query::Preference(w))
        }
        (1, 0) => Some(Query::Preference(ray_through(file, family0 - 1))),
        (2, 0) => {
            let (a, b) = (ray_through(file, family0 - 1), ray_through(file, family0));
            let mut w = [0.0f32; 8];
            for ((w, a), b) in w.iter_mut().zip(a).zip(b).take(m) {
                *w = 0.5 * (a + b);
            }
            Some(Query::Preference(w))
        }
        (3, 0) => {
            let mut t = [0.0f32; 8];
            if let (Some(a), Some(b)) = (file.anchor(0), file.anchor(1)) {
                for ((t, a), b) in t.iter_mut().zip(a.objectives).zip(b.objectives) {
                    *t = 0.5 * (a + b);
                }
            }
            Some(Query::Target(t))
        }
        _ => None,
    }
}
