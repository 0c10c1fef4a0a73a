//! Procedural textures for the generated scenes: hashed value noise, fractal sums of it, and the
//! patterns (checker ground, brick wall, striped objects) built on top.
//!
//! Every texture is a pure function of the surface point and a seed, so a scene renders the same
//! on any thread order, and has detail down to a few centimetres (about one pixel at the default
//! distance and focal length): feature matchers and homography estimation need real
//! high-frequency structure, which flat colours would not give.

use nalgebra::Vector3;

pub type Colour = Vector3<f64>;

/// A well-mixed 64-bit hash of a lattice point (splitmix64 finaliser over a linear mix).
fn hash3(ix: i64, iy: i64, iz: i64, seed: u64) -> u64 {
    let mut h = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (iz as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// Uniform value in [0, 1) attached to a lattice point.
pub fn lattice_value(ix: i64, iy: i64, iz: i64, seed: u64) -> f64 {
    (hash3(ix, iy, iz, seed) >> 11) as f64 / (1u64 << 53) as f64
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Trilinear value noise in [0, 1) with smoothstep interpolation (continuous, no lattice seams).
pub fn value_noise(p: Vector3<f64>, seed: u64) -> f64 {
    let base = p.map(f64::floor);
    let f = p - base;
    let (ix, iy, iz) = (base.x as i64, base.y as i64, base.z as i64);
    let (sx, sy, sz) = (smooth(f.x), smooth(f.y), smooth(f.z));
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let v = |dx: i64, dy: i64, dz: i64| lattice_value(ix + dx, iy + dy, iz + dz, seed);
    let x00 = lerp(v(0, 0, 0), v(1, 0, 0), sx);
    let x10 = lerp(v(0, 1, 0), v(1, 1, 0), sx);
    let x01 = lerp(v(0, 0, 1), v(1, 0, 1), sx);
    let x11 = lerp(v(0, 1, 1), v(1, 1, 1), sx);
    lerp(lerp(x00, x10, sy), lerp(x01, x11, sy), sz)
}

/// Fractal sum of `octaves` value-noise layers starting at `frequency` (cycles per unit),
/// doubling frequency and halving amplitude each octave; normalised to [0, 1).
pub fn fractal_noise(p: Vector3<f64>, frequency: f64, octaves: u32, seed: u64) -> f64 {
    let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, frequency);
    for o in 0..octaves {
        sum += amp * value_noise(p * freq, seed.wrapping_add(o as u64 * 0x51_7CC1));
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

/// The ground: a 0.5-unit checker of two earthy tones, modulated by coarse and fine noise.
pub fn ground(p: Vector3<f64>, seed: u64) -> Colour {
    let cell = ((p.x / 0.5).floor() + (p.z / 0.5).floor()) as i64;
    let base = if cell.rem_euclid(2) == 0 {
        Colour::new(0.62, 0.55, 0.42)
    } else {
        Colour::new(0.36, 0.40, 0.30)
    };
    let coarse = fractal_noise(p, 1.5, 3, seed ^ 0xA1);
    let fine = fractal_noise(p, 12.0, 3, seed ^ 0xA2);
    base * (0.55 + 0.5 * coarse) + Colour::repeat(0.25 * (fine - 0.5))
}

/// The back wall: running-bond bricks (0.5 × 0.25 units, 3 cm mortar), each brick its own shade,
/// with noise for texture inside bricks.
pub fn brick_wall(p: Vector3<f64>, seed: u64) -> Colour {
    let (bw, bh, mortar) = (0.5, 0.25, 0.03);
    let row = (p.y / bh).floor();
    let shifted = p.x / bw
        + if (row as i64).rem_euclid(2) == 0 {
            0.0
        } else {
            0.5
        };
    let col = shifted.floor();
    let (fx, fy) = ((shifted - col) * bw, (p.y / bh - row) * bh);
    let fine = fractal_noise(p, 16.0, 3, seed ^ 0xB2);
    if fx < mortar || fy < mortar {
        return Colour::repeat(0.78 + 0.15 * (fine - 0.5));
    }
    let shade = lattice_value(col as i64, row as i64, 0, seed ^ 0xB1);
    let base = Colour::new(
        0.55 + 0.25 * shade,
        0.25 + 0.12 * shade,
        0.18 + 0.08 * shade,
    );
    base * (0.8 + 0.4 * fine)
}

/// A removable object's surface: its own hue in bands (period `stripe` units along height and
/// around its axis) with solid noise, so each object is distinct from the others and from the
/// background.
pub fn object_surface(local: Vector3<f64>, hue: Colour, seed: u64) -> Colour {
    let angle = local.z.atan2(local.x);
    let band = ((local.y / 0.12).floor() as i64
        + (angle / (std::f64::consts::PI / 6.0)).floor() as i64)
        .rem_euclid(2);
    let fine = fractal_noise(local, 10.0, 3, seed);
    let tint = if band == 0 { 1.0 } else { 0.6 };
    (hue * tint * (0.75 + 0.5 * fine)).map(|c| c.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_continuous_and_seeded() {
        let p = Vector3::new(1.3, -2.7, 0.45);
        let v = value_noise(p, 7);
        assert!((0.0..1.0).contains(&v));
        let near = value_noise(p + Vector3::repeat(1e-6), 7);
        assert!((v - near).abs() < 1e-4, "continuous: {v} vs {near}");
        assert_ne!(v, value_noise(p, 8), "the seed changes the field");
        assert_eq!(v, value_noise(p, 7), "deterministic");
    }

    #[test]
    fn textures_have_fine_detail() {
        // Neighbouring samples 2 cm apart must differ: the matchers need pixel-scale structure.
        let mut differences = 0.0;
        for i in 0..100 {
            let p = Vector3::new(i as f64 * 0.02, 0.0, -6.0);
            let q = p + Vector3::new(0.02, 0.0, 0.0);
            differences += (ground(p, 1) - ground(q, 1)).norm();
        }
        assert!(
            differences / 100.0 > 0.01,
            "mean step {}",
            differences / 100.0
        );
    }
}
