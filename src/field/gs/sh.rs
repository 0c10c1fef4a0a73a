//! Real spherical harmonics up to degree 3, in the ordering and normalisation the original 3DGS
//! code and every `.ply` viewer use, so coefficients written here mean the same thing elsewhere.

/// Coefficients per colour channel for the highest supported degree (3): (3 + 1)².
pub const MAX_COEFFS: usize = 16;
pub const MAX_DEGREE: u32 = 3;

pub const C0: f32 = 0.282_094_8;
pub(crate) const C1: f32 = 0.488_602_5;
pub(crate) const C2: [f32; 5] = [
    1.092_548_4,
    -1.092_548_4,
    0.315_391_57,
    -1.092_548_4,
    0.546_274_2,
];
pub(crate) const C3: [f32; 7] = [
    -0.590_043_6,
    2.890_611_4,
    -0.457_045_8,
    0.373_176_33,
    -0.457_045_8,
    1.445_305_7,
    -0.590_043_6,
];

/// Number of coefficients per channel used by `degree`.
pub fn num_coeffs(degree: u32) -> usize {
    ((degree.min(MAX_DEGREE) + 1) * (degree.min(MAX_DEGREE) + 1)) as usize
}

/// The basis functions evaluated at unit direction `d`; entries above `degree` are zero.
pub fn basis(degree: u32, d: [f32; 3]) -> [f32; MAX_COEFFS] {
    let mut y = [0.0; MAX_COEFFS];
    let [x, yy, z] = d;
    y[0] = C0;
    if degree >= 1 {
        y[1] = -C1 * yy;
        y[2] = C1 * z;
        y[3] = -C1 * x;
    }
    if degree >= 2 {
        let (xx, y2, zz) = (x * x, yy * yy, z * z);
        y[4] = C2[0] * x * yy;
        y[5] = C2[1] * yy * z;
        y[6] = C2[2] * (2.0 * zz - xx - y2);
        y[7] = C2[3] * x * z;
        y[8] = C2[4] * (xx - y2);
        if degree >= 3 {
            y[9] = C3[0] * yy * (3.0 * xx - y2);
            y[10] = C3[1] * x * yy * z;
            y[11] = C3[2] * yy * (4.0 * zz - xx - y2);
            y[12] = C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * y2);
            y[13] = C3[4] * x * (4.0 * zz - xx - y2);
            y[14] = C3[5] * z * (xx - y2);
            y[15] = C3[6] * x * (xx - 3.0 * y2);
        }
    }
    y
}

/// Vector-Jacobian product of the basis: ∂/∂d of Σₖ `weights[k]`·Yₖ(d), with the basis
/// polynomials' components of `d` treated as free (the caller chains the normalisation).
pub fn basis_vjp(degree: u32, d: [f32; 3], weights: &[f32; MAX_COEFFS]) -> [f32; 3] {
    let [x, y, z] = d;
    let w = weights;
    let mut g = [0.0f32; 3];
    let mut add = |k: usize, dx: f32, dy: f32, dz: f32| {
        g[0] += w[k] * dx;
        g[1] += w[k] * dy;
        g[2] += w[k] * dz;
    };
    if degree >= 1 {
        add(1, 0.0, -C1, 0.0);
        add(2, 0.0, 0.0, C1);
        add(3, -C1, 0.0, 0.0);
    }
    if degree >= 2 {
        add(4, C2[0] * y, C2[0] * x, 0.0);
        add(5, 0.0, C2[1] * z, C2[1] * y);
        add(6, -2.0 * C2[2] * x, -2.0 * C2[2] * y, 4.0 * C2[2] * z);
        add(7, C2[3] * z, 0.0, C2[3] * x);
        add(8, 2.0 * C2[4] * x, -2.0 * C2[4] * y, 0.0);
    }
    if degree >= 3 {
        let (xx, yy, zz) = (x * x, y * y, z * z);
        add(9, 6.0 * C3[0] * x * y, 3.0 * C3[0] * (xx - yy), 0.0);
        add(10, C3[1] * y * z, C3[1] * x * z, C3[1] * x * y);
        add(
            11,
            -2.0 * C3[2] * x * y,
            C3[2] * (4.0 * zz - xx - 3.0 * yy),
            8.0 * C3[2] * y * z,
        );
        add(
            12,
            -6.0 * C3[3] * x * z,
            -6.0 * C3[3] * y * z,
            C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy),
        );
        add(
            13,
            C3[4] * (4.0 * zz - 3.0 * xx - yy),
            -2.0 * C3[4] * x * y,
            8.0 * C3[4] * x * z,
        );
        add(
            14,
            2.0 * C3[5] * x * z,
            -2.0 * C3[5] * y * z,
            C3[5] * (xx - yy),
        );
        add(15, 3.0 * C3[6] * (xx - yy), -6.0 * C3[6] * x * y, 0.0);
    }
    g
}

/// The DC coefficient that produces colour `rgb` (the 3DGS convention: colour = C0·dc + 0.5).
pub fn rgb_to_dc(rgb: f32) -> f32 {
    (rgb - 0.5) / C0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_orthonormal_on_the_sphere() {
        // Monte-Carlo-free check: a Fibonacci sphere integrates low-degree products accurately.
        let n = 20_000;
        let mut gram = [[0.0f64; MAX_COEFFS]; MAX_COEFFS];
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let d = [(r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32];
            let y = basis(3, d);
            for a in 0..MAX_COEFFS {
                for b in 0..MAX_COEFFS {
                    gram[a][b] += (y[a] * y[b]) as f64 * 4.0 * std::f64::consts::PI / n as f64;
                }
            }
        }
        for (a, row) in gram.iter().enumerate() {
            for (b, &v) in row.iter().enumerate() {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 2e-3, "<Y{a}, Y{b}> = {v}");
            }
        }
    }

    #[test]
    fn degree_limits_the_basis() {
        let y = basis(1, [0.3, 0.4, 0.866]);
        assert!(y[1..4].iter().all(|v| *v != 0.0));
        assert!(y[4..].iter().all(|v| *v == 0.0));
        assert_eq!(num_coeffs(0), 1);
        assert_eq!(num_coeffs(3), 16);
        assert!((C0 * rgb_to_dc(0.8) + 0.5 - 0.8).abs() < 1e-6);
    }
    #[test]
    fn basis_vjp_matches_finite_differences() {
        let d = [0.31f32, -0.52, 0.79];
        let weights: [f32; MAX_COEFFS] = std::array::from_fn(|k| ((k * 7 % 5) as f32 - 2.0) * 0.3);
        let f = |d: [f32; 3]| -> f64 {
            basis(3, d)
                .iter()
                .zip(&weights)
                .map(|(a, b)| (*a as f64) * (*b as f64))
                .sum()
        };
        let g = basis_vjp(3, d, &weights);
        for axis in 0..3 {
            let eps = 1e-3;
            let mut p = d;
            p[axis] += eps;
            let mut m = d;
            m[axis] -= eps;
            let fd = ((f(p) - f(m)) / (2.0 * eps as f64)) as f32;
            assert!(
                (fd - g[axis]).abs() < 1e-3,
                "axis {axis}: {} vs {fd}",
                g[axis]
            );
        }
        assert_eq!(basis_vjp(0, d, &weights), [0.0; 3]);
    }
}
