//! Pictures of planar robots: PNG frames and an animated SVG of a trajectory.
//!
//! Self-contained (no image crates): capsules are rasterised with anti-aliased distance coverage and
//! written as uncompressed (stored-deflate) PNG; the SVG animates each capsule with SMIL so any browser
//! plays it.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::planar::{Capsule, PlanarEnv};

/// The geometry of one instant of a planar robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The robot's capsules in world coordinates (metres; x forward, y up).
    pub capsules: Vec<Capsule>,
    /// Whether to draw a floor at y = 0 (every planar robot but the Swimmer, seen from above).
    pub floor: bool,
}

impl Frame {
    /// Snapshot of an environment's current state.
    pub fn of(env: &PlanarEnv) -> Self {
        Self { capsules: env.capsules(), floor: env.has_floor() }
    }

    /// Mean of the capsule centres: the point the camera follows.
    fn centre(&self) -> [f32; 2] {
        let n = self.capsules.len().max(1) as f32;
        let (sx, sy) = self
            .capsules
            .iter()
            .fold((0.0, 0.0), |(x, y), c| (x + 0.5 * (c.a[0] + c.b[0]), y + 0.5 * (c.a[1] + c.b[1])));
        [sx / n, sy / n]
    }
}

/// Image size and scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Scale.
    pub pixels_per_metre: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { width: 480, height: 320, pixels_per_metre: 160.0 }
    }
}

/// An RGB image, row-major from the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes.
    pub rgb: Vec<u8>,
}

const SKY: [u8; 3] = [235, 240, 248];
const GROUND: [u8; 3] = [190, 205, 180];
const TICK: [u8; 3] = [120, 140, 110];
const BODY: [[u8; 3]; 4] = [[200, 120, 60], [70, 110, 190], [60, 150, 90], [170, 70, 140]];

/// Camera: world point at the image centre (x followed; y fixed for walkers so that hops are visible).
fn camera(frame: &Frame) -> [f32; 2] {
    let c = frame.centre();
    if frame.floor { [c[0], 0.8] } else { c }
}

fn seg_dist(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (apx, apy) = (p[0] - a[0], p[1] - a[1]);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 { ((apx * abx + apy * aby) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (dx, dy) = (apx - t * abx, apy - t * aby);
    (dx * dx + dy * dy).sqrt()
}

fn blend(dst: &mut [u8], src: [u8; 3], alpha: f32) {
    for k in 0..3 {
        dst[k] = (f32::from(dst[k]) * (1.0 - alpha) + f32::from(src[k]) * alpha).round() as u8;
    }
}

/// Rasterises one frame.
pub fn render(frame: &Frame, opts: &RenderOptions) -> Image {
    let (w, h) = (opts.width as usize, opts.height as usize);
    let s = opts.pixels_per_metre;
    let cam = camera(frame);
    // Pixel centre → world.
    let to_world = |px: usize, py: usize| {
        [cam[0] + (px as f32 + 0.5 - w as f32 / 2.0) / s, cam[1] - (py as f32 + 0.5 - h as f32 / 2.0) / s]
    };
    let mut rgb = vec![0u8; w * h * 3];
    for py in 0..h {
        for px in 0..w {
            let p = to_world(px, py);
            let o = (py * w + px) * 3;
            let mut c = SKY;
            if frame.floor && p[1] < 0.0 {
                // Ticks every 0.5 m make forward motion visible while the camera follows.
                let phase = (p[0] / 0.5).rem_euclid(1.0);
                c = if phase < 2.0 / (0.5 * s) && p[1] > -0.06 { TICK } else { GROUND };
            }
            rgb[o..o + 3].copy_from_slice(&c);
        }
    }
    for (i, cap) in frame.capsules.iter().enumerate() {
        let colour = BODY[i % BODY.len()];
        // Only the capsule's bounding box, in pixels.
        let lo = [cap.a[0].min(cap.b[0]) - cap.radius, cap.a[1].min(cap.b[1]) - cap.radius];
        let hi = [cap.a[0].max(cap.b[0]) + cap.radius, cap.a[1].max(cap.b[1]) + cap.radius];
        let to_px = |x: f32, y: f32| ((x - cam[0]) * s + w as f32 / 2.0, (cam[1] - y) * s + h as f32 / 2.0);
        let (x0, y0) = to_px(lo[0], hi[1]);
        let (x1, y1) = to_px(hi[0], lo[1]);
        let clampi = |v: f32, n: usize| (v.floor().max(0.0) as usize).min(n);
        for py in clampi(y0 - 1.0, h)..clampi(y1 + 2.0, h) {
            for px in clampi(x0 - 1.0, w)..clampi(x1 + 2.0, w) {
                let d = (seg_dist(to_world(px, py), cap.a, cap.b) - cap.radius) * s;
                let alpha = (0.5 - d).clamp(0.0, 1.0);
                if alpha > 0.0 {
                    let o = (py * w + px) * 3;
                    blend(&mut rgb[o..o + 3], colour, alpha);
                }
            }
        }
    }
    Image { width: opts.width, height: opts.height, rgb }
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

impl Image {
    /// The image as a PNG file (8-bit RGB, zlib stream of stored blocks).
    pub fn to_png(&self) -> Vec<u8> {
        let mut raw = Vec::with_capacity(self.rgb.len() + self.height as usize);
        for row in self.rgb.chunks(self.width as usize * 3) {
            raw.push(0); // filter: none
            raw.extend_from_slice(row);
        }
        let mut z = vec![0x78, 0x01];
        let blocks: Vec<&[u8]> = raw.chunks(65_535).collect();
        for (i, b) in blocks.iter().enumerate() {
            z.push(u8::from(i + 1 == blocks.len()));
            let len = b.len() as u16;
            z.extend_from_slice(&len.to_le_bytes());
            z.extend_from_slice(&(!len).to_le_bytes());
            z.extend_from_slice(b);
        }
        let (mut a, mut b) = (1u32, 0u32);
        for &x in &raw {
            a = (a + u32::from(x)) % 65_521;
            b = (b + a) % 65_521;
        }
        z.extend_from_slice(&((b << 16) | a).to_be_bytes());
        let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
        let mut ihdr = Vec::with_capacity(13);
        ihdr.extend_from_slice(&self.width.to_be_bytes());
        ihdr.extend_from_slice(&self.height.to_be_bytes());
        ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
        chunk(&mut out, b"IHDR", &ihdr);
        chunk(&mut out, b"IDAT", &z);
        chunk(&mut out, b"IEND", &[]);
        out
    }
}

/// Writes every frame as `dir/frame_00000.png`, … and returns the paths.
pub fn write_png_frames(frames: &[Frame], dir: &Path, opts: &RenderOptions) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let path = dir.join(format!("frame_{i:05}.png"));
            std::fs::File::create(&path)?.write_all(&render(f, opts).to_png())?;
            Ok(path)
        })
        .collect()
}

/// An animated SVG (SMIL) of a trajectory sampled every `dt` seconds; the camera follows the robot as in
/// [`render`]. Loops forever.
pub fn trajectory_svg(frames: &[Frame], dt: f32, opts: &RenderOptions) -> String {
    use std::fmt::Write as _;
    let (w, h, s) = (opts.width as f32, opts.height as f32, opts.pixels_per_metre);
    let total = (frames.len().max(1) as f32 * dt).max(1e-3);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}"><rect width="100%" height="100%" fill="rgb({},{},{})"/>"#,
        SKY[0], SKY[1], SKY[2]
    );
    let Some(first) = frames.first() else {
        svg.push_str("</svg>\n");
        return svg;
    };
    let px = |f: &Frame, p: [f32; 2]| {
        let cam = camera(f);
        ((p[0] - cam[0]) * s + w / 2.0, (cam[1] - p[1]) * s + h / 2.0)
    };
    if first.floor {
        let ground_y = h / 2.0 + camera(first)[1] * s;
        let _ = writeln!(
            svg,
            r#"<rect x="0" y="{ground_y:.1}" width="{w}" height="{:.1}" fill="rgb({},{},{})"/>"#,
            (h - ground_y).max(0.0),
            GROUND[0],
            GROUND[1],
            GROUND[2]
        );
        // Floor ticks scroll against the camera.
        let mut xs = String::new();
        for f in frames {
            let _ = write!(xs, "{:.1};", -camera(f)[0] * s);
        }
        let _ = write!(
            svg,
            r#"<g><animateTransform attributeName="transform" type="translate" values="{}" dur="{total}s" calcMode="discrete" repeatCount="indefinite"/>"#,
            xs.trim_end_matches(';')
        );
        let span = (frames.iter().map(|f| camera(f)[0]).fold(0.0f32, |m, x| m.max(x.abs())) + w / s) as i32 * 2 + 2;
        for k in -span..=span {
            let x = k as f32 * 0.5 * s + w / 2.0;
            let _ = write!(
                svg,
                r#"<rect x="{x:.1}" y="{ground_y:.1}" width="2" height="8" fill="rgb({},{},{})"/>"#,
                TICK[0], TICK[1], TICK[2]
            );
        }
        svg.push_str("</g>\n");
    }
    for (i, cap) in first.capsules.iter().enumerate() {
        let c = BODY[i % BODY.len()];
        let (mut x1s, mut y1s, mut x2s, mut y2s) = (String::new(), String::new(), String::new(), String::new());
        for f in frames {
            let Some(k) = f.capsules.get(i) else { continue };
            let (x1, y1) = px(f, k.a);
            let (x2, y2) = px(f, k.b);
            let _ = write!(x1s, "{x1:.1};");
            let _ = write!(y1s, "{y1:.1};");
            let _ = write!(x2s, "{x2:.1};");
            let _ = write!(y2s, "{y2:.1};");
        }
        let (x1, y1) = px(first, cap.a);
        let (x2, y2) = px(first, cap.b);
        let _ = write!(
            svg,
            r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="rgb({},{},{})" stroke-width="{:.1}" stroke-linecap="round">"#,
            c[0],
            c[1],
            c[2],
            2.0 * cap.radius * s
        );
        for (attr, vals) in [("x1", x1s), ("y1", y1s), ("x2", x2s), ("y2", y2s)] {
            let _ = write!(
                svg,
                r#"<animate attributeName="{attr}" values="{}" dur="{total}s" calcMode="discrete" repeatCount="indefinite"/>"#,
                vals.trim_end_matches(';')
            );
        }
        svg.push_str("</line>\n");
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MoEnv;

    fn frames(name: &str, n: usize) -> Vec<Frame> {
        let mut env = match PlanarEnv::new(name) {
            Ok(e) => e,
            Err(e) => panic!("{e}"),
        };
        env.reset(0);
        let act = env.spec().act_dim;
        (0..n)
            .map(|t| {
                let a: Vec<f32> = (0..act).map(|k| (t as f32 * 0.5 + k as f32).sin()).collect();
                let _ = env.step(&a);
                Frame::of(&env)
            })
            .collect()
    }

    #[test]
    fn frames_show_a_robot_that_moves() {
        let opts = RenderOptions::default();
        let fs = frames("hopper", 30);
        let imgs: Vec<Image> = fs.iter().step_by(10).map(|f| render(f, &opts)).collect();
        for img in &imgs {
            assert_eq!(img.rgb.len(), (opts.width * opts.height * 3) as usize);
            let robot = img.rgb.chunks(3).filter(|p| BODY.iter().any(|c| c == *p)).count();
            let ground = img.rgb.chunks(3).filter(|p| *p == GROUND).count();
            // The hopper is ≈1.5 m × 0.1 m: thousands of pixels at 160 px/m; the floor fills the bottom.
            assert!(robot > 1000, "only {robot} robot pixels");
            assert!(ground > 10_000, "only {ground} ground pixels");
        }
        assert_ne!(imgs[0], imgs[2], "the robot did not move between frames");
        let swim = render(&frames("swimmer", 1)[0], &opts);
        assert!(swim.rgb.chunks(3).filter(|p| BODY.iter().any(|c| c == *p)).count() > 1000);
    }

    #[test]
    fn png_is_well_formed() {
        let img = Image { width: 300, height: 250, rgb: (0..300 * 250 * 3).map(|i| (i % 251) as u8).collect() };
        let png = img.to_png();
        assert_eq!(&png[..8], &[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]);
        // Walk the chunks and check every CRC; reassemble the stored deflate blocks.
        let mut i = 8;
        let mut idat = Vec::new();
        let mut kinds = Vec::new();
        while i < png.len() {
            let len = u32::from_be_bytes([png[i], png[i + 1], png[i + 2], png[i + 3]]) as usize;
            let body = &png[i + 4..i + 8 + len];
            let crc = u32::from_be_bytes([png[i + 8 + len], png[i + 9 + len], png[i + 10 + len], png[i + 11 + len]]);
            assert_eq!(crc32(body), crc);
            kinds.push(body[..4].to_vec());
            if &body[..4] == b"IDAT" {
                idat.extend_from_slice(&body[4..]);
            }
            i += 12 + len;
        }
        assert_eq!(kinds, vec![b"IHDR".to_vec(), b"IDAT".to_vec(), b"IEND".to_vec()]);
        let mut raw = Vec::new();
        let mut j = 2;
        loop {
            let last = idat[j] & 1 == 1;
            let len = u16::from_le_bytes([idat[j + 1], idat[j + 2]]) as usize;
            raw.extend_from_slice(&idat[j + 5..j + 5 + len]);
            j += 5 + len;
            if last {
                break;
            }
        }
        assert_eq!(raw.len(), 250 * (1 + 300 * 3));
        assert_eq!(&raw[1..4], &img.rgb[..3]);
    }

    #[test]
    fn svg_animates_every_capsule() {
        let fs = frames("halfcheetah", 20);
        let svg = trajectory_svg(&fs, 0.05, &RenderOptions::default());
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<line").count(), fs[0].capsules.len());
        assert_eq!(svg.matches("attributeName=\"x1\"").count(), fs[0].capsules.len());
        let dir = std::env::temp_dir().join(format!("pgmorl-render-{}", std::process::id()));
        let paths = match write_png_frames(&fs[..3], &dir, &RenderOptions::default()) {
            Ok(p) => p,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(paths.len(), 3);
        assert!(paths.iter().all(|p| p.metadata().map(|m| m.len() > 1000).unwrap_or(false)));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
