//! The tile rasteriser: forward and hand-written backward, in plain Rust over slices.
//!
//! Forward, as 3DGS/gsplat: project each splat with the pinhole model, EWA 2D covariance
//! `J W Σ Wᵀ Jᵀ + 0.3·I` (the 0.3 px low-pass), cull behind the near plane, bin into 16×16
//! tiles in global depth order (so every tile list is already sorted front to back), and
//! composite per pixel: α = min(0.99, o·exp(−½dᵀΣ⁻¹d)), skip α < 1/255, stop before the
//! transmittance would fall below 1e−4. Tiles run in parallel with rayon.
//!
//! Backward walks each pixel's list back to front, recovering the transmittance before every
//! splat by division (α ≤ 0.99 keeps that stable), then chains the 2D gradients through the
//! projection to the splat parameters, including the path through the SH view direction
//! (colour depends on the mean via d = (μ − c)/|μ − c|).
//!
//! The splat footprint is the square of half-width `ceil(k·σ_max)` with `k = sqrt(2 ln(255 o))`,
//! the distance beyond which `o·exp(−½m²) < 1/255` anyway, so tiling drops nothing the
//! per-pixel rule would keep; the brute-force reference in the tests relies on that.
//!
//! One file over the usual size on purpose: the backward mirrors the forward step for step
//! (the same projection parts, the same tile walk in reverse, the same skip and stop rules), and
//! keeping both in one place is what lets a reader check one against the other; the constants
//! they share with the GPU kernels are in `constants`, the tests in `raster/tests.rs`.

// Small fixed-size matrix and per-channel arithmetic reads clearest with explicit indices.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use super::sh;
use super::splats::{Group, Splats, sigmoid};
use crate::scene::{Camera, Pose};

pub use super::constants::TILE;
use super::constants::{ALPHA_MAX, ALPHA_MIN, FRUSTUM_MARGIN, LOW_PASS, NEAR, T_MIN};

#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    #[error(
        "camera {id} uses the {model} model with non-zero distortion {distortion:?}; the Gaussian \
         rasteriser supports pinhole cameras only (undistort the images first)"
    )]
    NotPinhole {
        id: u32,
        model: &'static str,
        distortion: Vec<f64>,
    },
    #[error("camera {id} has an empty image ({width}×{height})")]
    EmptyImage { id: u32, width: u32, height: u32 },
}

/// A pinhole camera and its world-to-camera transform, in f32, ready for rendering.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderCamera {
    pub width: usize,
    pub height: usize,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// World-to-camera rotation, row-major.
    pub rot: [[f32; 3]; 3],
    pub trans: [f32; 3],
    /// Camera centre in world coordinates (for SH view directions).
    pub center: [f32; 3],
}

impl RenderCamera {
    /// From a scene camera and its camera-to-world pose; non-pinhole cameras with distortion
    /// are rejected.
    pub fn new(camera: &Camera, cam_to_world: &Pose) -> Result<Self, RasterError> {
        if !camera.is_pinhole() {
            return Err(RasterError::NotPinhole {
                id: camera.id,
                model: camera.model.colmap_name(),
                distortion: camera.distortion().to_vec(),
            });
        }
        if camera.width == 0 || camera.height == 0 {
            return Err(RasterError::EmptyImage {
                id: camera.id,
                width: camera.width,
                height: camera.height,
            });
        }
        let r_wc = cam_to_world.rotation.transpose();
        let t_wc = -(r_wc * cam_to_world.translation);
        let mut rot = [[0.0; 3]; 3];
        for (i, row) in rot.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = r_wc[(i, j)] as f32;
            }
        }
        let c = cam_to_world.translation;
        Ok(Self {
            width: camera.width as usize,
            height: camera.height as usize,
            fx: camera.fx() as f32,
            fy: camera.fy() as f32,
            cx: camera.cx() as f32,
            cy: camera.cy() as f32,
            rot,
            trans: [t_wc.x as f32, t_wc.y as f32, t_wc.z as f32],
            center: [c.x as f32, c.y as f32, c.z as f32],
        })
    }

    fn tiles_x(&self) -> usize {
        self.width.div_ceil(TILE)
    }
    fn tiles_y(&self) -> usize {
        self.height.div_ceil(TILE)
    }
}

/// A splat as seen by one camera.
#[derive(Clone, Copy, Debug, Default)]
pub struct Projected {
    pub mean2d: [f32; 2],
    /// Inverse 2D covariance (a, b, c) of [[a, b], [b, c]].
    pub conic: [f32; 3],
    pub depth: f32,
    pub color: [f32; 3],
    pub opacity: f32,
    /// Half-width of the footprint in pixels; 0 = culled.
    pub radius: f32,
    /// `ln(1 / (255·opacity))`: below this falloff exponent α < 1/255, so the pixel is skipped
    /// without evaluating the exponential.
    pub min_power: f32,
}

/// A forward pass: the image plus what the backward pass needs.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub width: usize,
    pub height: usize,
    /// RGB, row-major, 3 floats per pixel.
    pub image: Vec<f32>,
    /// Accumulated opacity per pixel (1 − final transmittance).
    pub alpha: Vec<f32>,
    pub background: [f32; 3],
    pub sh_degree: u32,
    pub projected: Vec<Projected>,
    tile_lists: Vec<Vec<u32>>,
    final_t: Vec<f32>,
    /// Per pixel: how many entries of its tile list the forward pass walked.
    n_walked: Vec<u32>,
}

impl Rendered {
    /// Number of splats that touched at least one tile.
    pub fn visible_count(&self) -> usize {
        self.projected.iter().filter(|p| p.radius > 0.0).count()
    }

    /// The longest tile list and the furthest any pixel walked along its list: the GPU tests
    /// check with these that their scenes make the kernels cross shared-memory batches.
    #[cfg(all(test, feature = "gpu"))]
    pub(crate) fn longest_list_and_walk(&self) -> (usize, u32) {
        let list = self.tile_lists.iter().map(Vec::len).max().unwrap_or(0);
        (list, self.n_walked.iter().copied().max().unwrap_or(0))
    }
}

/// Gradients of the loss with respect to every parameter group, plus the per-splat norm of
/// the screen-space mean gradient (in NDC units, as gsplat's densification criterion).
#[derive(Clone, Debug)]
pub struct Gradients {
    pub data: [Vec<f32>; 6],
    pub mean2d_norm: Vec<f32>,
    pub visible: Vec<bool>,
    /// Projected radius as a fraction of the larger image side (0 when culled), for the
    /// screen-space size rule of densification.
    pub radius2d: Vec<f32>,
}

impl Gradients {
    pub fn group(&self, g: Group) -> &[f32] {
        &self.data[g.index()]
    }
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|v| v.iter().all(|x| x.is_finite()))
    }
}

type Mat3 = [[f32; 3]; 3];

/// Normalised quaternion (w, x, y, z), its norm before normalising, and its rotation matrix.
pub(crate) fn quat_to_rot(q: [f32; 4]) -> ([f32; 4], f32, Mat3) {
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        .sqrt()
        .max(1e-12);
    let [w, x, y, z] = [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm];
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    ([w, x, y, z], norm, r)
}

fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

fn transpose(a: &Mat3) -> Mat3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

/// Everything about one splat's projection that the backward pass reuses.
struct ProjectionParts {
    p_cam: [f32; 3],
    /// Camera-space x/z and y/z after clamping to the widened frustum, and whether clamped.
    tx: f32,
    ty: f32,
    clamped: [bool; 2],
    rot: Mat3,
    quat_n: [f32; 4],
    quat_norm: f32,
    scale: [f32; 3],
    cov3: Mat3,
    cov2: [f32; 3],
}

fn project_parts(splats: &Splats, i: usize, cam: &RenderCamera) -> Option<ProjectionParts> {
    let m = splats.mean(i);
    let w = &cam.rot;
    let p_cam = [
        w[0][0] * m[0] + w[0][1] * m[1] + w[0][2] * m[2] + cam.trans[0],
        w[1][0] * m[0] + w[1][1] * m[1] + w[1][2] * m[2] + cam.trans[1],
        w[2][0] * m[0] + w[2][1] * m[1] + w[2][2] * m[2] + cam.trans[2],
    ];
    if p_cam[2].is_nan() || p_cam[2] <= NEAR {
        return None;
    }
    let q = splats.get(Group::Quats, i);
    let (quat_n, quat_norm, rot) = quat_to_rot([q[0], q[1], q[2], q[3]]);
    let ls = splats.get(Group::LogScales, i);
    let scale = [ls[0].exp(), ls[1].exp(), ls[2].exp()];
    // Σ = R S Sᵀ Rᵀ
    let mut rs = rot;
    for row in rs.iter_mut() {
        for j in 0..3 {
            row[j] *= scale[j];
        }
    }
    let cov3 = matmul(&rs, &transpose(&rs));
    // Clamp the projected position used in the Jacobian to the field of view widened by 30 %
    // of its half-width, as 3DGS does, so splats far outside the image get no huge footprints.
    let (wf, hf) = (cam.width as f32, cam.height as f32);
    let margin_x = FRUSTUM_MARGIN * 0.5 * wf / cam.fx;
    let margin_y = FRUSTUM_MARGIN * 0.5 * hf / cam.fy;
    let (x, y, z) = (p_cam[0] / p_cam[2], p_cam[1] / p_cam[2], p_cam[2]);
    let tx = x.clamp(
        -cam.cx / cam.fx - margin_x,
        (wf - cam.cx) / cam.fx + margin_x,
    );
    let ty = y.clamp(
        -cam.cy / cam.fy - margin_y,
        (hf - cam.cy) / cam.fy + margin_y,
    );
    let clamped = [tx != x, ty != y];
    // M = J W (2×3), Σ2 = M Σ Mᵀ
    let mm = projection_jacobian(cam, w, tx, ty, z);
    let mut ms = [[0.0f32; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            ms[r][c] = mm[r][0] * cov3[0][c] + mm[r][1] * cov3[1][c] + mm[r][2] * cov3[2][c];
        }
    }
    let dot = |a: &[f32; 3], b: &[f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let cov2 = [
        dot(&ms[0], &mm[0]) + LOW_PASS,
        dot(&ms[0], &mm[1]),
        dot(&ms[1], &mm[1]) + LOW_PASS,
    ];
    Some(ProjectionParts {
        p_cam,
        tx,
        ty,
        clamped,
        rot,
        quat_n,
        quat_norm,
        scale,
        cov3,
        cov2,
    })
}

/// Unit direction from the camera centre to splat `i`, and the distance it was divided by.
fn view_dir(splats: &Splats, i: usize, cam: &RenderCamera) -> ([f32; 3], f32) {
    let m = splats.mean(i);
    let d = [
        m[0] - cam.center[0],
        m[1] - cam.center[1],
        m[2] - cam.center[2],
    ];
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
    ([d[0] / n, d[1] / n, d[2] / n], n)
}

/// Colour of splat `i` seen from `cam`, before the clamp at zero.
fn sh_color(splats: &Splats, i: usize, cam: &RenderCamera, degree: u32) -> [f32; 3] {
    let y = sh::basis(degree, view_dir(splats, i, cam).0);
    let mut c = [0.5f32; 3];
    for (k, yk) in y.iter().enumerate().take(sh::num_coeffs(degree)) {
        let coeff = splats.sh_coeff(i, k);
        for ch in 0..3 {
            c[ch] += yk * coeff[ch];
        }
    }
    c
}

/// Projects every splat (culled ones get radius 0).
pub fn project(splats: &Splats, cam: &RenderCamera, sh_degree: u32) -> Vec<Projected> {
    (0..splats.len())
        .into_par_iter()
        .map(|i| {
            let Some(parts) = project_parts(splats, i, cam) else {
                return Projected::default();
            };
            let [a, b, c] = parts.cov2;
            let det = a * c - b * b;
            if det.is_nan() || det <= 0.0 {
                return Projected::default();
            }
            let opacity = sigmoid(splats.group(Group::OpacityLogits)[i]);
            if opacity < ALPHA_MIN {
                return Projected::default();
            }
            let mid = 0.5 * (a + c);
            let lambda_max = mid + (mid * mid - det).max(0.0).sqrt();
            let extent = (2.0 * (255.0 * opacity).ln()).max(0.0).sqrt();
            let radius = (extent * lambda_max.sqrt()).ceil();
            let z = parts.p_cam[2];
            let mean2d = [
                cam.fx * parts.p_cam[0] / z + cam.cx,
                cam.fy * parts.p_cam[1] / z + cam.cy,
            ];
            if radius <= 0.0
                || mean2d[0] + radius < 0.0
                || mean2d[0] - radius > cam.width as f32
                || mean2d[1] + radius < 0.0
                || mean2d[1] - radius > cam.height as f32
            {
                return Projected::default();
            }
            let raw = sh_color(splats, i, cam, sh_degree);
            Projected {
                mean2d,
                conic: [c / det, -b / det, a / det],
                depth: z,
                color: [raw[0].max(0.0), raw[1].max(0.0), raw[2].max(0.0)],
                opacity,
                radius,
                min_power: (ALPHA_MIN / opacity).ln(),
            }
        })
        .collect()
}

/// Inclusive tile range a footprint covers.
fn tile_range(p: &Projected, cam: &RenderCamera) -> (usize, usize, usize, usize) {
    let x0 = ((p.mean2d[0] - p.radius).floor().max(0.0) as usize) / TILE;
    let y0 = ((p.mean2d[1] - p.radius).floor().max(0.0) as usize) / TILE;
    let x1 = (((p.mean2d[0] + p.radius).ceil().max(0.0) as usize) / TILE).min(cam.tiles_x() - 1);
    let y1 = (((p.mean2d[1] + p.radius).ceil().max(0.0) as usize) / TILE).min(cam.tiles_y() - 1);
    (x0, y0, x1, y1)
}

fn bin_tiles(projected: &[Projected], cam: &RenderCamera) -> Vec<Vec<u32>> {
    let mut order: Vec<u32> = (0..projected.len() as u32)
        .filter(|&i| projected[i as usize].radius > 0.0)
        .collect();
    order.par_sort_unstable_by(|&a, &b| {
        projected[a as usize]
            .depth
            .total_cmp(&projected[b as usize].depth)
            .then(a.cmp(&b))
    });
    let mut lists = vec![Vec::new(); cam.tiles_x() * cam.tiles_y()];
    for &i in &order {
        let (x0, y0, x1, y1) = tile_range(&projected[i as usize], cam);
        for ty in y0..=y1 {
            for tx in x0..=x1 {
                lists[ty * cam.tiles_x() + tx].push(i);
            }
        }
    }
    lists
}

/// Gaussian falloff exponent at pixel centre (px, py); positive values are numerical noise.
#[inline]
fn power_at(p: &Projected, px: f32, py: f32) -> (f32, f32, f32) {
    let dx = px - p.mean2d[0];
    let dy = py - p.mean2d[1];
    let [a, b, c] = p.conic;
    (-0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy, dx, dy)
}

/// Whether the AVX2 pixel loops (`simd`) can run here; otherwise the scalar loops do.
pub(crate) fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        simd::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A tile's pixel block (edge tiles are smaller than 16×16).
#[derive(Clone, Copy, Debug)]
struct TileRect {
    x0: usize,
    y0: usize,
    width: usize,
    height: usize,
}

fn tile_rect(tile: usize, cam: &RenderCamera) -> TileRect {
    let (tx, ty) = (tile % cam.tiles_x(), tile / cam.tiles_x());
    let (x0, y0) = (tx * TILE, ty * TILE);
    TileRect {
        x0,
        y0,
        width: TILE.min(cam.width - x0),
        height: TILE.min(cam.height - y0),
    }
}

/// A tile's forward results for its in-image pixels in row-major order: colour before the
/// background, final transmittance, list entries walked.
struct TileOut {
    color: Vec<[f32; 3]>,
    t: Vec<f32>,
    n: Vec<u32>,
}

/// Renders `splats` from `cam` with SH bands up to `sh_degree` over `background`.
pub fn render(
    splats: &Splats,
    cam: &RenderCamera,
    sh_degree: u32,
    background: [f32; 3],
) -> Rendered {
    render_with(splats, cam, sh_degree, background, simd_available())
}

/// [`render`] with the pixel loops chosen by the caller (the tests compare both).
pub(crate) fn render_with(
    splats: &Splats,
    cam: &RenderCamera,
    sh_degree: u32,
    background: [f32; 3],
    use_simd: bool,
) -> Rendered {
    let projected = project(splats, cam, sh_degree);
    let tile_lists = bin_tiles(&projected, cam);
    let (w, h) = (cam.width, cam.height);
    let tx_count = cam.tiles_x();
    let tiles: Vec<TileOut> = tile_lists
        .par_iter()
        .enumerate()
        .map(|(tile, list)| {
            #[cfg(target_arch = "x86_64")]
            if use_simd {
                // SAFETY: `use_simd` is only true where `simd::available()` said so.
                return unsafe { simd::forward_tile(&projected, list, tile_rect(tile, cam)) };
            }
            let _ = use_simd;
            let (tx, ty) = (tile % tx_count, tile / tx_count);
            let mut out = TileOut {
                color: Vec::with_capacity(TILE * TILE),
                t: Vec::with_capacity(TILE * TILE),
                n: Vec::with_capacity(TILE * TILE),
            };
            for py in ty * TILE..((ty + 1) * TILE).min(h) {
                for px in tx * TILE..((tx + 1) * TILE).min(w) {
                    let (fx, fy) = (px as f32 + 0.5, py as f32 + 0.5);
                    let mut t = 1.0f32;
                    let mut c = [0.0f32; 3];
                    let mut walked = 0u32;
                    for (k, &gi) in list.iter().enumerate() {
                        let p = &projected[gi as usize];
                        let (power, _, _) = power_at(p, fx, fy);
                        walked = k as u32 + 1;
                        if power > 0.0 || power < p.min_power {
                            continue;
                        }
                        let alpha = (p.opacity * power.exp()).min(ALPHA_MAX);
                        if alpha < ALPHA_MIN {
                            continue;
                        }
                        let next_t = t * (1.0 - alpha);
                        if next_t < T_MIN {
                            walked = k as u32;
                            break;
                        }
                        for ch in 0..3 {
                            c[ch] += p.color[ch] * alpha * t;
                        }
                        t = next_t;
                    }
                    out.color.push(c);
                    out.t.push(t);
                    out.n.push(walked);
                }
            }
            out
        })
        .collect();
    let mut image = vec![0.0f32; w * h * 3];
    let mut alpha = vec![0.0f32; w * h];
    let mut final_t = vec![1.0f32; w * h];
    let mut n_walked = vec![0u32; w * h];
    for (tile, out) in tiles.iter().enumerate() {
        let (tx, ty) = (tile % tx_count, tile / tx_count);
        let mut k = 0;
        for py in ty * TILE..((ty + 1) * TILE).min(h) {
            for px in tx * TILE..((tx + 1) * TILE).min(w) {
                let pix = py * w + px;
                let t = out.t[k];
                for ch in 0..3 {
                    image[pix * 3 + ch] = out.color[k][ch] + t * background[ch];
                }
                alpha[pix] = 1.0 - t;
                final_t[pix] = t;
                n_walked[pix] = out.n[k];
                k += 1;
            }
        }
    }
    Rendered {
        width: w,
        height: h,
        image,
        alpha,
        background,
        sh_degree,
        projected,
        tile_lists,
        final_t,
        n_walked,
    }
}

/// Screen-space gradients of one splat: mean2d (2), conic (3), colour (3), opacity (1).
type Grad2d = [f32; 9];

/// Backward pass: gradients of the loss for every parameter given `d_image` = ∂L/∂image
/// (same layout as `Rendered::image`).
pub fn backward(splats: &Splats, cam: &RenderCamera, fwd: &Rendered, d_image: &[f32]) -> Gradients {
    backward_with(splats, cam, fwd, d_image, simd_available())
}

/// [`backward`] with the pixel loops chosen by the caller; use the same choice as the
/// forward pass (the backward divides out the forward's exact α values).
pub(crate) fn backward_with(
    splats: &Splats,
    cam: &RenderCamera,
    fwd: &Rendered,
    d_image: &[f32],
    use_simd: bool,
) -> Gradients {
    let (w, h) = (fwd.width, fwd.height);
    let tx_count = cam.tiles_x();
    let projected = &fwd.projected;
    #[cfg(target_arch = "x86_64")]
    let inputs = simd::BackwardInputs {
        width: w,
        final_t: &fwd.final_t,
        n_walked: &fwd.n_walked,
        d_image,
        background: fwd.background,
    };
    let per_tile: Vec<Vec<Grad2d>> = fwd
        .tile_lists
        .par_iter()
        .enumerate()
        .map(|(tile, list)| {
            if list.is_empty() {
                return Vec::new();
            }
            #[cfg(target_arch = "x86_64")]
            if use_simd {
                // SAFETY: `use_simd` is only true where `simd::available()` said so.
                return unsafe {
                    simd::backward_tile(projected, list, tile_rect(tile, cam), &inputs)
                };
            }
            let _ = use_simd;
            let mut g = vec![[0.0f32; 9]; list.len()];
            let (tx, ty) = (tile % tx_count, tile / tx_count);
            for py in ty * TILE..((ty + 1) * TILE).min(h) {
                for px in tx * TILE..((tx + 1) * TILE).min(w) {
                    let pix = py * w + px;
                    let dc = [d_image[pix * 3], d_image[pix * 3 + 1], d_image[pix * 3 + 2]];
                    if dc == [0.0; 3] {
                        continue;
                    }
                    let (fx, fy) = (px as f32 + 0.5, py as f32 + 0.5);
                    let mut t_after = fwd.final_t[pix];
                    // Colour of everything behind the current splat, normalised by the
                    // transmittance in front of it; starts as the background.
                    let mut behind = fwd.background;
                    for k in (0..fwd.n_walked[pix] as usize).rev() {
                        let p = &projected[list[k] as usize];
                        let (power, dx, dy) = power_at(p, fx, fy);
                        if power > 0.0 || power < p.min_power {
                            continue;
                        }
                        let gauss = power.exp();
                        let raw_alpha = p.opacity * gauss;
                        let alpha = raw_alpha.min(ALPHA_MAX);
                        if alpha < ALPHA_MIN {
                            continue;
                        }
                        let t_before = t_after / (1.0 - alpha);
                        let weight = alpha * t_before;
                        let gk = &mut g[k];
                        let mut d_alpha = 0.0;
                        for ch in 0..3 {
                            gk[5 + ch] += weight * dc[ch];
                            d_alpha += (p.color[ch] - behind[ch]) * dc[ch];
                        }
                        d_alpha *= t_before;
                        for ch in 0..3 {
                            behind[ch] = alpha * p.color[ch] + (1.0 - alpha) * behind[ch];
                        }
                        t_after = t_before;
                        if raw_alpha >= ALPHA_MAX {
                            continue; // clamped: no gradient to opacity or shape
                        }
                        gk[8] += gauss * d_alpha;
                        let d_power = alpha * d_alpha;
                        let [a, b, c] = p.conic;
                        // power = −½(a dx² + c dy²) − b dx dy, dx = px − mean_x
                        gk[0] += d_power * (a * dx + b * dy);
                        gk[1] += d_power * (b * dx + c * dy);
                        gk[2] += d_power * (-0.5 * dx * dx);
                        gk[3] += d_power * (-dx * dy);
                        gk[4] += d_power * (-0.5 * dy * dy);
                    }
                }
            }
            g
        })
        .collect();
    let n = splats.len();
    let mut g2d = vec![[0.0f32; 9]; n];
    for (list, g) in fwd.tile_lists.iter().zip(&per_tile) {
        for (&gi, gk) in list.iter().zip(g) {
            let acc = &mut g2d[gi as usize];
            for (a, b) in acc.iter_mut().zip(gk) {
                *a += b;
            }
        }
    }
    let per_splat: Vec<SplatGrad> = (0..n)
        .into_par_iter()
        .map(|i| {
            if projected[i].radius > 0.0 {
                splat_backward(splats, i, cam, &projected[i], &g2d[i], fwd.sh_degree)
            } else {
                SplatGrad::default()
            }
        })
        .collect();
    let mut data: [Vec<f32>; 6] = Default::default();
    for g in Group::ALL {
        data[g.index()] = vec![0.0; n * g.stride()];
    }
    let mut mean2d_norm = vec![0.0; n];
    let mut visible = vec![false; n];
    let mut radius2d = vec![0.0; n];
    let side = w.max(h).max(1) as f32;
    for (i, sg) in per_splat.iter().enumerate() {
        data[0][i * 3..i * 3 + 3].copy_from_slice(&sg.mean);
        data[1][i * 3..i * 3 + 3].copy_from_slice(&sg.log_scale);
        data[2][i * 4..i * 4 + 4].copy_from_slice(&sg.quat);
        data[3][i] = sg.opacity_logit;
        data[4][i * 3..i * 3 + 3].copy_from_slice(&sg.sh[..3]);
        data[5][i * 45..i * 45 + 45].copy_from_slice(&sg.sh[3..]);
        visible[i] = projected[i].radius > 0.0;
        radius2d[i] = projected[i].radius.max(0.0) / side;
        let gx = g2d[i][0] * 0.5 * w as f32;
        let gy = g2d[i][1] * 0.5 * h as f32;
        mean2d_norm[i] = (gx * gx + gy * gy).sqrt();
    }
    Gradients {
        data,
        mean2d_norm,
        visible,
        radius2d,
    }
}

#[derive(Clone, Debug)]
struct SplatGrad {
    mean: [f32; 3],
    log_scale: [f32; 3],
    quat: [f32; 4],
    opacity_logit: f32,
    sh: [f32; 48],
}

impl Default for SplatGrad {
    fn default() -> Self {
        Self {
            mean: [0.0; 3],
            log_scale: [0.0; 3],
            quat: [0.0; 4],
            opacity_logit: 0.0,
            sh: [0.0; 48],
        }
    }
}

/// Chains one splat's screen-space gradients back to its parameters.
fn splat_backward(
    splats: &Splats,
    i: usize,
    cam: &RenderCamera,
    proj: &Projected,
    g: &Grad2d,
    sh_degree: u32,
) -> SplatGrad {
    let mut out = SplatGrad::default();
    let Some(parts) = project_parts(splats, i, cam) else {
        return out;
    };
    // Opacity through the sigmoid.
    out.opacity_logit = g[8] * proj.opacity * (1.0 - proj.opacity);
    // Colour through the clamp and the SH basis.
    let raw = sh_color(splats, i, cam, sh_degree);
    let (dir, dir_len) = view_dir(splats, i, cam);
    let y = sh::basis(sh_degree, dir);
    // ∂L/∂Yₖ, for the view-direction path to the mean.
    let mut g_basis = [0.0f32; sh::MAX_COEFFS];
    for ch in 0..3 {
        if raw[ch] < 0.0 {
            continue;
        }
        for k in 0..sh::num_coeffs(sh_degree) {
            out.sh[k * 3 + ch] = y[k] * g[5 + ch];
            g_basis[k] += splats.sh_coeff(i, k)[ch] * g[5 + ch];
        }
    }
    // d = v/|v| with v = μ − camera centre: ∂d/∂v = (I − d dᵀ)/|v|.
    let g_dir = sh::basis_vjp(sh_degree, dir, &g_basis);
    let along = g_dir[0] * dir[0] + g_dir[1] * dir[1] + g_dir[2] * dir[2];
    let g_mean_from_colour: [f32; 3] =
        std::array::from_fn(|k| (g_dir[k] - dir[k] * along) / dir_len);
    // Conic (a, b, c) → Σ2: with C = Σ2⁻¹, ∂L/∂Σ2 = −C Gc C, where Gc is the symmetric matrix
    // gradient of C (the off-diagonal b appears twice in the quadratic form).
    let [ca, cb, cc] = proj.conic;
    let cmat = [[ca, cb], [cb, cc]];
    let gc = [[g[2], 0.5 * g[3]], [0.5 * g[3], g[4]]];
    let mut tmp = [[0.0f32; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            tmp[r][c] = gc[r][0] * cmat[0][c] + gc[r][1] * cmat[1][c];
        }
    }
    let mut g_cov2 = [[0.0f32; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            g_cov2[r][c] = -(cmat[r][0] * tmp[0][c] + cmat[r][1] * tmp[1][c]);
        }
    }
    // Σ2 = M Σ Mᵀ + 0.3 I with M = J W.
    let w = &cam.rot;
    let z = parts.p_cam[2];
    let (tx, ty) = (parts.tx, parts.ty);
    let mm = projection_jacobian(cam, w, tx, ty, z);
    // ∂L/∂Σ = Mᵀ G M
    let mut g_cov3 = [[0.0f32; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            let mut s = 0.0;
            for r in 0..2 {
                for c in 0..2 {
                    s += mm[r][a] * g_cov2[r][c] * mm[c][b];
                }
            }
            g_cov3[a][b] = s;
        }
    }
    // ∂L/∂M = 2 G M Σ (G and Σ symmetric)
    let cov3 = &parts.cov3;
    let mut g_m = [[0.0f32; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            let mut s = 0.0;
            for k in 0..2 {
                for l in 0..3 {
                    s += g_cov2[r][k] * mm[k][l] * cov3[l][c];
                }
            }
            g_m[r][c] = 2.0 * s;
        }
    }
    // ∂L/∂J = ∂L/∂M Wᵀ
    let mut g_j = [[0.0f32; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            g_j[r][c] = g_m[r][0] * w[c][0] + g_m[r][1] * w[c][1] + g_m[r][2] * w[c][2];
        }
    }
    // J's entries depend on the camera-space point; the clamped components carry no gradient.
    let (x, y_) = (parts.p_cam[0], parts.p_cam[1]);
    let mut g_pcam = [0.0f32; 3];
    let z2 = z * z;
    g_pcam[2] += g_j[0][0] * (-cam.fx / z2) + g_j[1][1] * (-cam.fy / z2);
    if parts.clamped[0] {
        g_pcam[2] += g_j[0][2] * (cam.fx * tx / z2);
    } else {
        g_pcam[0] += g_j[0][2] * (-cam.fx / z2);
        g_pcam[2] += g_j[0][2] * (2.0 * cam.fx * x / (z2 * z));
    }
    if parts.clamped[1] {
        g_pcam[2] += g_j[1][2] * (cam.fy * ty / z2);
    } else {
        g_pcam[1] += g_j[1][2] * (-cam.fy / z2);
        g_pcam[2] += g_j[1][2] * (2.0 * cam.fy * y_ / (z2 * z));
    }
    // mean2d = (fx x/z + cx, fy y/z + cy)
    g_pcam[0] += g[0] * cam.fx / z;
    g_pcam[1] += g[1] * cam.fy / z;
    g_pcam[2] += -g[0] * cam.fx * x / z2 - g[1] * cam.fy * y_ / z2;
    // p_cam = W μ + t
    for (k, gm) in out.mean.iter_mut().enumerate() {
        *gm =
            w[0][k] * g_pcam[0] + w[1][k] * g_pcam[1] + w[2][k] * g_pcam[2] + g_mean_from_colour[k];
    }
    // Σ = (R S)(R S)ᵀ: ∂L/∂(RS) = 2 ∂L/∂Σ (R S).
    let rot = &parts.rot;
    let s = parts.scale;
    let mut rs = *rot;
    for row in rs.iter_mut() {
        for jj in 0..3 {
            row[jj] *= s[jj];
        }
    }
    let mut g_rs = [[0.0f32; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            g_rs[a][b] =
                2.0 * (g_cov3[a][0] * rs[0][b] + g_cov3[a][1] * rs[1][b] + g_cov3[a][2] * rs[2][b]);
        }
    }
    let mut g_r = [[0.0f32; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            g_r[a][b] = g_rs[a][b] * s[b];
        }
    }
    for b in 0..3 {
        let d_scale = g_rs[0][b] * rot[0][b] + g_rs[1][b] * rot[1][b] + g_rs[2][b] * rot[2][b];
        out.log_scale[b] = d_scale * s[b];
    }
    // Rotation matrix → normalised quaternion → raw quaternion.
    let [qw, qx, qy, qz] = parts.quat_n;
    let gr = &g_r;
    let dw = 2.0
        * (-qz * gr[0][1] + qy * gr[0][2] + qz * gr[1][0] - qx * gr[1][2] - qy * gr[2][0]
            + qx * gr[2][1]);
    let dx = 2.0
        * (qy * gr[0][1] + qz * gr[0][2] + qy * gr[1][0] - 2.0 * qx * gr[1][1] - qw * gr[1][2]
            + qz * gr[2][0]
            + qw * gr[2][1]
            - 2.0 * qx * gr[2][2]);
    let dy = 2.0
        * (-2.0 * qy * gr[0][0] + qx * gr[0][1] + qw * gr[0][2] + qx * gr[1][0] + qz * gr[1][2]
            - qw * gr[2][0]
            + qz * gr[2][1]
            - 2.0 * qy * gr[2][2]);
    let dz = 2.0
        * (-2.0 * qz * gr[0][0] - qw * gr[0][1] + qx * gr[0][2] + qw * gr[1][0]
            - 2.0 * qz * gr[1][1]
            + qy * gr[1][2]
            + qx * gr[2][0]
            + qy * gr[2][1]);
    let gq = [dw, dx, dy, dz];
    let dot = gq[0] * qw + gq[1] * qx + gq[2] * qy + gq[3] * qz;
    let qn = parts.quat_n;
    for k in 0..4 {
        out.quat[k] = (gq[k] - qn[k] * dot) / parts.quat_norm;
    }
    out
}

/// M = J·W (2×3): the EWA projection's Jacobian J at the (clamped) normalised position (tx, ty)
/// and depth z, times the world-to-camera rotation W. Forward and backward both use it, so
/// Σ2 = M Σ Mᵀ is computed one way only.
fn projection_jacobian(
    cam: &RenderCamera,
    w: &[[f32; 3]; 3],
    tx: f32,
    ty: f32,
    z: f32,
) -> [[f32; 3]; 2] {
    let j = [
        [cam.fx / z, 0.0, -cam.fx * tx / z],
        [0.0, cam.fy / z, -cam.fy * ty / z],
    ];
    let mut mm = [[0.0f32; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            mm[r][c] = j[r][0] * w[0][c] + j[r][1] * w[1][c] + j[r][2] * w[2][c];
        }
    }
    mm
}

#[cfg(target_arch = "x86_64")]
mod simd;

#[cfg(test)]
pub(crate) mod tests;
