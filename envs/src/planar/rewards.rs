//! Objective and termination rules of the PGMORL reference environments (mit-gfx/PGMORL
//! `environments/*.py`), one small pure function per term so each can be unit-tested.

/// The alive bonus every PGMORL locomotion objective carries (`alive_bonus = 1.0`).
pub(crate) const ALIVE_BONUS: f32 = 1.0;

/// Σ ctrl², the energy used by every energy objective (on the clipped, range-scaled control).
pub(crate) fn ctrl_sq(ctrl: &[f32]) -> f32 {
    ctrl.iter().map(|c| c * c).sum()
}

/// Energy efficiency of HalfCheetah, Walker2d and Hopper-v3: `4 − Σctrl² + alive`.
pub(crate) fn energy(ctrl: &[f32]) -> f32 {
    4.0 - ctrl_sq(ctrl) + ALIVE_BONUS
}

/// MO-Hopper-v2 running objective: `1.5·vx + alive − 2e-4·Σctrl²`.
pub(crate) fn hopper_run(vx: f32, ctrl: &[f32]) -> f32 {
    1.5 * vx + ALIVE_BONUS - 2e-4 * ctrl_sq(ctrl)
}

/// MO-Hopper-v2 jumping objective: `12·(z − z0) + alive − 2e-4·Σctrl²`.
pub(crate) fn hopper_jump(z: f32, z0: f32, ctrl: &[f32]) -> f32 {
    12.0 * (z - z0) + ALIVE_BONUS - 2e-4 * ctrl_sq(ctrl)
}

/// MO-Hopper-v3 running objective (no control cost): `1.5·vx + alive`.
pub(crate) fn hopper3_run(vx: f32) -> f32 {
    1.5 * vx + ALIVE_BONUS
}

/// MO-Hopper-v3 jumping objective (no control cost): `12·(z − z0) + alive`.
pub(crate) fn hopper3_jump(z: f32, z0: f32) -> f32 {
    12.0 * (z - z0) + ALIVE_BONUS
}

/// MO-HalfCheetah-v2 running objective: `min(4, vx) + alive`.
pub(crate) fn cheetah_run(vx: f32) -> f32 {
    vx.min(4.0) + ALIVE_BONUS
}

/// MO-Walker2d-v2 speed objective: `vx + alive`.
pub(crate) fn walker_speed(vx: f32) -> f32 {
    vx + ALIVE_BONUS
}

/// MO-Swimmer-v2 forward objective: `vx` (no bonus).
pub(crate) fn swimmer_forward(vx: f32) -> f32 {
    vx
}

/// MO-Swimmer-v2 energy objective: `0.3 − 0.15·Σctrl²`.
pub(crate) fn swimmer_energy(ctrl: &[f32]) -> f32 {
    0.3 - 0.15 * ctrl_sq(ctrl)
}

/// Hopper is done unless the torso is above 0.4 m and every angle (root pitch and the three hinges,
/// `state_vector()[2..6]`) is below 90° in magnitude.
pub(crate) fn hopper_done(qpos: &[f32]) -> bool {
    let right = std::f32::consts::FRAC_PI_2;
    !(qpos[1] > 0.4 && qpos[2..6].iter().all(|a| a.abs() < right))
}

/// Walker2d is done unless 0.8 < z < 2 and −1 < pitch < 1.
pub(crate) fn walker_done(qpos: &[f32]) -> bool {
    !(qpos[1] > 0.8 && qpos[1] < 2.0 && qpos[2] > -1.0 && qpos[2] < 1.0)
}

/// HalfCheetah (PGMORL only) is done when the body pitch reaches 50°.
pub(crate) fn cheetah_done(qpos: &[f32]) -> bool {
    qpos[2].abs() >= 50f32.to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_terms() {
        assert_eq!(energy(&[0.0; 6]), 5.0);
        assert_eq!(energy(&[1.0, -1.0, 0.0]), 3.0);
        assert_eq!(ctrl_sq(&[2.0, 2.0, 4.0]), 24.0);
        assert_eq!(swimmer_energy(&[0.0, 0.0]), 0.3);
        assert!((swimmer_energy(&[1.0, 1.0]) - 0.0).abs() < 1e-7);
    }

    #[test]
    fn hopper_terms() {
        assert_eq!(hopper_run(0.0, &[0.0; 3]), 1.0);
        assert!((hopper_run(2.0, &[2.0, 2.0, 4.0]) - (3.0 + 1.0 - 24.0 * 2e-4)).abs() < 1e-6);
        assert_eq!(hopper_jump(1.25, 1.25, &[0.0; 3]), 1.0);
        assert!((hopper_jump(1.5, 1.25, &[0.0; 3]) - 4.0).abs() < 1e-6);
        assert_eq!(hopper3_run(1.0), 2.5);
        assert!((hopper3_jump(1.0, 1.25) - (-2.0)).abs() < 1e-6);
    }

    #[test]
    fn speed_terms() {
        assert_eq!(cheetah_run(10.0), 5.0);
        assert_eq!(cheetah_run(-1.0), 0.0);
        assert_eq!(walker_speed(1.5), 2.5);
        assert_eq!(swimmer_forward(-0.2), -0.2);
    }

    #[test]
    fn terminations() {
        assert!(!hopper_done(&[0.0, 1.25, 0.0, 0.0, 0.0, 0.0]));
        assert!(hopper_done(&[0.0, 0.39, 0.0, 0.0, 0.0, 0.0]));
        assert!(hopper_done(&[0.0, 1.25, 0.0, 0.0, -1.6, 0.0]));
        assert!(!walker_done(&[0.0, 1.25, 0.5]));
        assert!(walker_done(&[0.0, 2.1, 0.0]));
        assert!(walker_done(&[0.0, 1.2, -1.0]));
        assert!(!cheetah_done(&[0.0, 0.0, 0.8]));
        assert!(cheetah_done(&[0.0, 0.0, -0.9]));
    }
}
