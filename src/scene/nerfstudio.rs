//! nerfstudio / instant-ngp `transforms.json`.
//!
//! Poses are camera-to-world 4×4 matrices in the OpenGL/Blender camera convention (x right,
//! y up, looking down −z); ours is OpenCV (y down, +z forward), so the rotation's second and
//! third columns are negated and nothing else changes (the world frame is kept; instant-ngp's
//! `scale`/`offset` and nerfstudio's auto-orientation are training-time normalisations, not part
//! of the capture, and are ignored).
//!
//! Intrinsics: `fl_x`, `fl_y`, `cx`, `cy`, `w`, `h` per frame or at the top level (per-frame
//! values win); `camera_angle_x` (Blender/instant-ngp) gives `fl_x = w / (2 tan(angle / 2))`;
//! a missing `fl_y` equals `fl_x`, a missing principal point is the image centre, a missing size
//! is read from the image. Distortion: `camera_model: "OPENCV_FISHEYE"` → COLMAP's
//! OPENCV_FISHEYE (k1..k4); otherwise non-zero k1, k2, p1, p2 → OPENCV, and non-zero k3 or k4 →
//! FULL_OPENCV; all zero → PINHOLE. Frames with equal intrinsics share one camera.
//! `file_path` is relative to the json's folder; a path without extension (Blender's synthetic
//! scenes) gets `.png`.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use super::{Camera, CameraModel, Pose, SceneError};

pub const TRANSFORMS_FILE: &str = "transforms.json";

#[derive(Clone, Debug, Default, Deserialize)]
struct Intrinsics {
    fl_x: Option<f64>,
    fl_y: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    w: Option<f64>,
    h: Option<f64>,
    camera_angle_x: Option<f64>,
    camera_angle_y: Option<f64>,
    k1: Option<f64>,
    k2: Option<f64>,
    k3: Option<f64>,
    k4: Option<f64>,
    p1: Option<f64>,
    p2: Option<f64>,
    camera_model: Option<String>,
}

impl Intrinsics {
    /// Per-frame values override the global ones.
    fn or(&self, global: &Intrinsics) -> Intrinsics {
        Intrinsics {
            fl_x: self.fl_x.or(global.fl_x),
            fl_y: self.fl_y.or(global.fl_y),
            cx: self.cx.or(global.cx),
            cy: self.cy.or(global.cy),
            w: self.w.or(global.w),
            h: self.h.or(global.h),
            camera_angle_x: self.camera_angle_x.or(global.camera_angle_x),
            camera_angle_y: self.camera_angle_y.or(global.camera_angle_y),
            k1: self.k1.or(global.k1),
            k2: self.k2.or(global.k2),
            k3: self.k3.or(global.k3),
            k4: self.k4.or(global.k4),
            p1: self.p1.or(global.p1),
            p2: self.p2.or(global.p2),
            camera_model: self.camera_model.clone().or(global.camera_model.clone()),
        }
    }
}

#[derive(Debug, Deserialize)]
struct Frame {
    file_path: String,
    transform_matrix: [[f64; 4]; 4],
    #[serde(flatten)]
    intrinsics: Intrinsics,
}

#[derive(Debug, Deserialize)]
struct Transforms {
    #[serde(flatten)]
    intrinsics: Intrinsics,
    frames: Vec<Frame>,
}

/// One frame of `transforms.json`, converted.
#[derive(Clone, Debug, PartialEq)]
pub struct NerfstudioFrame {
    pub image_path: PathBuf,
    pub name: String,
    pub cam_to_world: Pose,
    /// The frame's camera; `id` is left 0, the loader numbers distinct cameras.
    pub camera: Camera,
}

/// Converts an OpenGL camera-to-world matrix into our OpenCV pose.
pub fn pose_from_opengl(m: &[[f64; 4]; 4]) -> Pose {
    let r = Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    );
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    Pose {
        rotation: r * flip,
        translation: Vector3::new(m[0][3], m[1][3], m[2][3]),
    }
}

/// Our OpenCV pose as the OpenGL camera-to-world matrix nerfstudio writes (the inverse of
/// [`pose_from_opengl`]).
pub fn pose_to_opengl(pose: &Pose) -> [[f64; 4]; 4] {
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let r = pose.rotation * flip;
    let t = pose.translation;
    [
        [r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x],
        [r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y],
        [r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Reads `transforms.json`; images are located but their sizes are only read when the json
/// does not give them.
pub fn read_transforms(path: &Path) -> Result<Vec<NerfstudioFrame>, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::read(path, e))?;
    parse_transforms(path, &text)
}

/// [`read_transforms`] on the file's text; images are looked up beside `path`.
pub fn parse_transforms(path: &Path, text: &str) -> Result<Vec<NerfstudioFrame>, SceneError> {
    let transforms: Transforms = serde_json::from_str(text).map_err(|e| SceneError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        message: e.to_string(),
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    transforms
        .frames
        .iter()
        .enumerate()
        .map(|(index, frame)| {
            let image_path = resolve_image(base, &frame.file_path);
            let name = image_path
                .file_name()
                .and_then(|n| n.to_str())
                .ok_or_else(|| {
                    SceneError::invalid(
                        path,
                        format!(
                            "frame {index}: file_path `{}` has no file name",
                            frame.file_path
                        ),
                    )
                })?
                .to_string();
            if frame
                .transform_matrix
                .iter()
                .flatten()
                .any(|v| !v.is_finite())
            {
                return Err(SceneError::invalid(
                    path,
                    format!("frame {index} (`{name}`): transform_matrix has a non-finite value"),
                ));
            }
            let intrinsics = frame.intrinsics.or(&transforms.intrinsics);
            let camera = camera_of(path, index, &image_path, &intrinsics)?;
            Ok(NerfstudioFrame {
                image_path,
                name,
                cam_to_world: pose_from_opengl(&frame.transform_matrix),
                camera,
            })
        })
        .collect()
}

fn resolve_image(base: &Path, file_path: &str) -> PathBuf {
    let path = base.join(file_path);
    if path.extension().is_none() && !path.exists() {
        return path.with_extension("png");
    }
    path
}

fn camera_of(
    json: &Path,
    index: usize,
    image: &Path,
    i: &Intrinsics,
) -> Result<Camera, SceneError> {
    let bad = |message: String| SceneError::invalid(json, format!("frame {index}: {message}"));
    let (width, height) = match (i.w, i.h) {
        (Some(w), Some(h)) => (w, h),
        _ => {
            let (w, h) = super::images::image_size(image)?;
            (f64::from(w), f64::from(h))
        }
    };
    if !(width >= 1.0
        && height >= 1.0
        && width <= f64::from(u32::MAX)
        && height <= f64::from(u32::MAX))
    {
        return Err(bad(format!("impossible image size {width}×{height}")));
    }
    let from_angle = |angle: f64, size: f64| 0.5 * size / (0.5 * angle).tan();
    let fx = i
        .fl_x
        .or(i.camera_angle_x.map(|a| from_angle(a, width)))
        .ok_or_else(|| bad("no focal length (fl_x or camera_angle_x)".into()))?;
    let fy = i
        .fl_y
        .or(i.camera_angle_y.map(|a| from_angle(a, height)))
        .unwrap_or(fx);
    let cx = i.cx.unwrap_or(width / 2.0);
    let cy = i.cy.unwrap_or(height / 2.0);
    if ![fx, fy, cx, cy].iter().all(|v| v.is_finite()) || fx <= 0.0 || fy <= 0.0 {
        return Err(bad(format!(
            "invalid intrinsics fx={fx} fy={fy} cx={cx} cy={cy}"
        )));
    }
    let k = |v: Option<f64>| v.unwrap_or(0.0);
    let (k1, k2, k3, k4, p1, p2) = (k(i.k1), k(i.k2), k(i.k3), k(i.k4), k(i.p1), k(i.p2));
    let (model, params) = match i.camera_model.as_deref() {
        Some("OPENCV_FISHEYE") => (
            CameraModel::OpenCvFisheye,
            vec![fx, fy, cx, cy, k1, k2, k3, k4],
        ),
        Some("OPENCV") | Some("PINHOLE") | None => {
            if k3 != 0.0 || k4 != 0.0 {
                (
                    CameraModel::FullOpenCv,
                    vec![fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, 0.0, 0.0],
                )
            } else if [k1, k2, p1, p2].iter().any(|&v| v != 0.0) {
                (CameraModel::OpenCv, vec![fx, fy, cx, cy, k1, k2, p1, p2])
            } else {
                (CameraModel::Pinhole, vec![fx, fy, cx, cy])
            }
        }
        Some(other) => return Err(bad(format!("unsupported camera_model `{other}`"))),
    };
    Ok(Camera {
        id: 0,
        model,
        width: width.round() as u32,
        height: height.round() as u32,
        params,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn opengl_pose_becomes_opencv() {
        // An OpenGL camera at z = 4 looking down −z at the origin, y up.
        let m = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 4.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let pose = pose_from_opengl(&m);
        let origin_cam = pose.world_to_camera(&Point3::origin());
        assert!((origin_cam - Point3::new(0.0, 0.0, 4.0)).norm() < 1e-12);
        // A point above the origin (+y world = up) must appear above the centre (smaller v).
        let above = pose.world_to_camera(&Point3::new(0.0, 1.0, 0.0));
        assert!(above.y < 0.0);
        assert!((pose.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn intrinsics_models_and_overrides() {
        let dir = tempfile::tempdir().unwrap();
        let json = dir.path().join(TRANSFORMS_FILE);
        let eye = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
        std::fs::write(
            &json,
            format!(
                r#"{{"camera_angle_x": 0.6911112070083618, "w": 800, "h": 800,
                    "frames": [
                      {{"file_path": "./train/r_0", "transform_matrix": {eye}}},
                      {{"file_path": "b.jpg", "transform_matrix": {eye},
                        "fl_x": 500, "fl_y": 510, "cx": 401, "cy": 399, "k1": 0.1, "p2": 0.01}},
                      {{"file_path": "c.jpg", "transform_matrix": {eye},
                        "fl_x": 500, "k3": 0.02}},
                      {{"file_path": "d.jpg", "transform_matrix": {eye},
                        "fl_x": 300, "camera_model": "OPENCV_FISHEYE", "k4": 0.5}}
                    ]}}"#
            ),
        )
        .unwrap();
        let frames = read_transforms(&json).unwrap();
        assert_eq!(frames[0].image_path, dir.path().join("./train/r_0.png"));
        assert_eq!(frames[0].name, "r_0.png");
        let blender = &frames[0].camera;
        assert_eq!(blender.model, CameraModel::Pinhole);
        // NeRF's Blender scenes: focal 1111.11 px at 800 px.
        assert!(
            (blender.fx() - 1111.1110311937682).abs() < 1e-6,
            "{}",
            blender.fx()
        );
        assert_eq!((blender.cx(), blender.cy()), (400.0, 400.0));
        assert_eq!(frames[1].camera.model, CameraModel::OpenCv);
        assert_eq!(
            frames[1].camera.params,
            vec![500.0, 510.0, 401.0, 399.0, 0.1, 0.0, 0.0, 0.01]
        );
        assert_eq!(frames[2].camera.model, CameraModel::FullOpenCv);
        assert_eq!(frames[2].camera.params[8], 0.02);
        assert_eq!(frames[3].camera.model, CameraModel::OpenCvFisheye);
        assert_eq!(frames[3].camera.params[7], 0.5);
    }

    #[test]
    fn missing_focal_and_bad_json_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let json = dir.path().join(TRANSFORMS_FILE);
        let eye = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
        std::fs::write(
            &json,
            format!(r#"{{"w": 8, "h": 8, "frames": [{{"file_path": "a.png", "transform_matrix": {eye}}}]}}"#),
        )
        .unwrap();
        let err = read_transforms(&json).unwrap_err().to_string();
        assert!(
            err.contains("transforms.json") && err.contains("focal"),
            "{err}"
        );
        std::fs::write(&json, r#"{"frames": [{"file_path": 3}]}"#).unwrap();
        let err = read_transforms(&json).unwrap_err().to_string();
        assert!(err.contains("transforms.json, line 1"), "{err}");
    }
}
