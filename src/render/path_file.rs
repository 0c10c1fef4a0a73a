//! nerfstudio's camera-path JSON (what its viewer saves and `ns-render camera-path` reads), read
//! and written, so a path homer rendered can be edited in any tool that speaks it and rendered
//! again, and a path made in nerfstudio's viewer renders here.
//!
//! The format: `render_width`, `render_height`, `fps`, `seconds`, `camera_type` (only
//! `perspective` is taken), `camera_path` (one entry a frame: `camera_to_world` a row-major 4×4,
//! OpenGL axes: x right, y up, z back; `fov` vertical, in degrees; `aspect`), and `keyframes`
//! (the viewer's key poses: `matrix`, the same 4×4, `fov`, `aspect`). As in `ns-render`, frames
//! come from `camera_path` when it has any, each a pinhole camera of the render size with focal
//! length `(render_height / 2) / tan(fov / 2)` on both axes and the principal point at the image
//! centre (`aspect` is the viewer's window and does not change the render). A file with only
//! `keyframes` is interpolated through them (`render::path::interp_with`, fov linearly, back to
//! the first when `is_cycle`) to `fps × seconds` frames. Matrices may also be nested 4×4 or 3×4
//! lists, as some exporters write them.
//!
//! Poses are read in the scene's own world frame: a path saved by nerfstudio's viewer is in the
//! frame of its trained model, which is the scene's only when its data parser did not rescale or
//! re-orient the poses (`dataparser_transforms.json` is not applied here). The conversion from
//! OpenGL to homer's OpenCV axes is the scene loader's (`scene::nerfstudio`).

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::{Value, json};

use super::path::interp_with;
use crate::fsutil::WriteError;
use crate::scene::nerfstudio::{pose_from_opengl, pose_to_opengl};
use crate::scene::{Camera, Pose};

#[derive(Debug, thiserror::Error)]
pub enum PathFileError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One frame (or key pose) of a path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathFrame {
    pub pose: Pose,
    /// Vertical field of view, degrees.
    pub fov: f64,
}

/// A camera path as rendered: the render size, the rate, and a pose and field of view a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraPath {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// The key poses the path was made from (written as nerfstudio's `keyframes`).
    pub keyframes: Vec<PathFrame>,
    pub frames: Vec<PathFrame>,
    /// How it was made (`interp`, `spiral`, `ellipse`, or `file`), recorded under `homer`.
    pub source: String,
}

/// Vertical field of view (degrees) of a pinhole with focal length `fy` and image height `h`.
pub fn vertical_fov(fy: f64, height: u32) -> f64 {
    (2.0 * (f64::from(height) / (2.0 * fy)).atan()).to_degrees()
}

impl CameraPath {
    /// The camera of a frame with field of view `fov` (see the module note).
    pub fn camera(&self, fov: f64) -> Camera {
        let f = f64::from(self.height) / 2.0 / (fov.to_radians() / 2.0).tan();
        Camera::pinhole(
            0,
            self.width,
            self.height,
            f,
            f,
            f64::from(self.width) / 2.0,
            f64::from(self.height) / 2.0,
        )
    }

    /// Length in seconds at its rate.
    pub fn seconds(&self) -> f64 {
        self.frames.len() as f64 / self.fps
    }

    /// The path as nerfstudio's JSON (with a `homer` note of how it was made).
    pub fn to_json(&self) -> Value {
        let aspect = f64::from(self.width) / f64::from(self.height);
        let flat = |p: &Pose| -> Vec<f64> { pose_to_opengl(p).iter().flatten().copied().collect() };
        let default_fov = self.frames.first().map_or(50.0, |f| f.fov);
        json!({
            "camera_type": "perspective",
            "render_width": self.width,
            "render_height": self.height,
            "fps": self.fps,
            "seconds": self.seconds(),
            "is_cycle": false,
            "smoothness_value": 0.0,
            "default_fov": default_fov,
            "default_transition_sec": if self.keyframes.len() > 1 {
                self.seconds() / (self.keyframes.len() - 1) as f64
            } else {
                self.seconds()
            },
            "keyframes": self.keyframes.iter().map(|k| json!({
                "matrix": flat(&k.pose),
                "fov": k.fov,
                "aspect": aspect,
                "override_transition_enabled": false,
                "override_transition_sec": null,
            })).collect::<Vec<_>>(),
            "camera_path": self.frames.iter().map(|f| json!({
                "camera_to_world": flat(&f.pose),
                "fov": f.fov,
                "aspect": aspect,
            })).collect::<Vec<_>>(),
            "homer": {"path": self.source, "frames": self.frames.len()},
        })
    }

    /// Writes the JSON atomically.
    pub fn write(&self, path: &Path) -> Result<(), PathFileError> {
        Ok(crate::fsutil::write_json_atomic(path, &self.to_json())?)
    }

    /// Reads a camera-path file; `fps` overrides its rate (and, for a keyframe-only file, the
    /// frame count follows it).
    pub fn read(path: &Path, fps: Option<f64>) -> Result<Self, PathFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| PathFileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text, fps)
    }

    /// [`CameraPath::read`] on the file's text (`path` names it in errors).
    pub fn parse(path: &Path, text: &str, fps: Option<f64>) -> Result<Self, PathFileError> {
        let file: PathJson = serde_json::from_str(text).map_err(|e| PathFileError::Parse {
            path: path.to_path_buf(),
            line: e.line(),
            message: e.to_string(),
        })?;
        let invalid = |message: String| PathFileError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if let Some(kind) = &file.camera_type
            && !kind.eq_ignore_ascii_case("perspective")
        {
            return Err(invalid(format!(
                "camera_type `{kind}`: only perspective camera paths are rendered"
            )));
        }
        let size = |name: &str, v: Option<f64>| -> Result<u32, PathFileError> {
            match v {
                Some(v) if v.is_finite() && v >= 1.0 && v.fract() == 0.0 && v <= 16384.0 => {
                    Ok(v as u32)
                }
                Some(v) => Err(invalid(format!(
                    "{name} is {v}; it must be a whole number of pixels from 1 to 16384"
                ))),
                None => Err(invalid(format!("{name} is missing"))),
            }
        };
        let width = size("render_width", file.render_width)?;
        let height = size("render_height", file.render_height)?;
        let rate = fps.or(file.fps).unwrap_or(crate::video::DEFAULT_FPS);
        if !(rate.is_finite() && rate > 0.0) {
            return Err(invalid(format!("fps is {rate}; it must be above 0")));
        }
        let fov_of = |field: &str, fov: Option<f64>| -> Result<f64, PathFileError> {
            match fov.or(file.default_fov) {
                Some(f) if f.is_finite() && f > 0.0 && f < 180.0 => Ok(f),
                Some(f) => Err(invalid(format!(
                    "{field}.fov is {f}; a vertical field of view is between 0 and 180 degrees"
                ))),
                None => Err(invalid(format!(
                    "{field} has no fov and there is no default_fov"
                ))),
            }
        };
        let keyframes = file
            .keyframes
            .iter()
            .enumerate()
            .map(|(i, k)| {
                let field = format!("keyframes[{i}]");
                Ok(PathFrame {
                    pose: matrix_pose(&k.matrix, &format!("{field}.matrix")).map_err(&invalid)?,
                    fov: fov_of(&field, k.fov)?,
                })
            })
            .collect::<Result<Vec<_>, PathFileError>>()?;
        let mut frames = file
            .camera_path
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let field = format!("camera_path[{i}]");
                Ok(PathFrame {
                    pose: matrix_pose(&c.camera_to_world, &format!("{field}.camera_to_world"))
                        .map_err(&invalid)?,
                    fov: fov_of(&field, c.fov)?,
                })
            })
            .collect::<Result<Vec<_>, PathFileError>>()?;
        if frames.is_empty() {
            if keyframes.is_empty() {
                return Err(invalid(
                    "no camera_path entries and no keyframes: nothing to render".into(),
                ));
            }
            let seconds = file
                .seconds
                .filter(|s| s.is_finite() && *s > 0.0)
                .ok_or_else(|| {
                    invalid(
                        "a path of keyframes only needs `seconds` above 0 to know its frame count"
                            .into(),
                    )
                })?;
            let count = (seconds * rate).round().max(1.0) as usize;
            let mut keys = keyframes.clone();
            if file.is_cycle.unwrap_or(false) && keys.len() > 1 {
                keys.push(keys[0]);
            }
            let poses: Vec<Pose> = keys.iter().map(|k| k.pose).collect();
            let fovs: Vec<f64> = keys.iter().map(|k| k.fov).collect();
            frames = interp_with(&poses, &fovs, count)
                .into_iter()
                .map(|(pose, fov)| PathFrame { pose, fov })
                .collect();
        }
        Ok(Self {
            width,
            height,
            fps: rate,
            keyframes,
            frames,
            source: "file".into(),
        })
    }
}

#[derive(Deserialize)]
struct PathJson {
    camera_type: Option<String>,
    render_width: Option<f64>,
    render_height: Option<f64>,
    fps: Option<f64>,
    seconds: Option<f64>,
    is_cycle: Option<bool>,
    default_fov: Option<f64>,
    #[serde(default)]
    keyframes: Vec<KeyframeJson>,
    #[serde(default)]
    camera_path: Vec<FrameJson>,
}

#[derive(Deserialize)]
struct KeyframeJson {
    matrix: Value,
    fov: Option<f64>,
}

#[derive(Deserialize)]
struct FrameJson {
    camera_to_world: Value,
    fov: Option<f64>,
}

/// A camera-to-world matrix (flat 16 or 12 numbers row by row, or nested rows of 4) as a pose:
/// finite, its last row (when given) 0 0 0 1, its 3×3 part a rotation (no scale, no mirror).
fn matrix_pose(v: &Value, field: &str) -> Result<Pose, String> {
    let numbers: Vec<Option<f64>> = match v {
        Value::Array(rows) if rows.iter().all(Value::is_array) => rows
            .iter()
            .flat_map(|r| r.as_array().into_iter().flatten())
            .map(number)
            .collect(),
        Value::Array(flat) => flat.iter().map(number).collect(),
        // JSON has no NaN; some writers put it (or "NaN") in as a string.
        Value::String(s) => return Err(format!("{field} is the string `{s}`, not a matrix")),
        _ => return Err(format!("{field} is not a list of numbers")),
    };
    if numbers.len() != 16 && numbers.len() != 12 {
        return Err(format!(
            "{field} has {} numbers; a camera-to-world matrix has 16 (4×4) or 12 (3×4)",
            numbers.len()
        ));
    }
    let Some(m) = numbers.iter().copied().collect::<Option<Vec<f64>>>() else {
        return Err(format!(
            "{field} holds something that is not a number (NaN?)"
        ));
    };
    if m.iter().any(|x| !x.is_finite()) {
        return Err(format!("{field} has a non-finite value (NaN or infinity)"));
    }
    if m.len() == 16 && (m[12].abs() + m[13].abs() + m[14].abs() + (m[15] - 1.0).abs()) > 1e-6 {
        return Err(format!(
            "{field}'s last row is {:?}, not 0 0 0 1 (a camera-to-world matrix)",
            &m[12..16]
        ));
    }
    let rows = [
        [m[0], m[1], m[2], m[3]],
        [m[4], m[5], m[6], m[7]],
        [m[8], m[9], m[10], m[11]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let pose = pose_from_opengl(&rows);
    let r = pose.rotation;
    let err = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
    if err > 1e-3 || r.determinant() < 0.0 {
        return Err(format!(
            "{field}'s 3×3 part is not a rotation (scaled, sheared or mirrored; |RᵀR − I| = {err:.2e})"
        ));
    }
    Ok(pose)
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.parse::<f64>().ok().filter(|x| x.is_finite()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn sample() -> CameraPath {
        let up = Vector3::new(0.0, -1.0, 0.0);
        let keys: Vec<PathFrame> = (0..3)
            .map(|i| PathFrame {
                pose: Pose::look_at(Point3::new(i as f64 * 0.3, 0.1, -3.0), Point3::origin(), up),
                fov: 40.0 + i as f64,
            })
            .collect();
        let poses: Vec<Pose> = keys.iter().map(|k| k.pose).collect();
        let fovs: Vec<f64> = keys.iter().map(|k| k.fov).collect();
        CameraPath {
            width: 161,
            height: 91,
            fps: 24.0,
            frames: interp_with(&poses, &fovs, 9)
                .into_iter()
                .map(|(pose, fov)| PathFrame { pose, fov })
                .collect(),
            keyframes: keys,
            source: "interp".into(),
        }
    }

    #[test]
    fn a_written_path_reads_back_as_it_was() {
        let path = sample();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("camera_path.json");
        path.write(&file).unwrap();
        let back = CameraPath::read(&file, None).unwrap();
        assert_eq!((back.width, back.height, back.fps), (161, 91, 24.0));
        assert_eq!(back.frames.len(), 9);
        assert_eq!(back.keyframes.len(), 3);
        for (a, b) in path.frames.iter().zip(&back.frames) {
            assert!((a.pose.rotation - b.pose.rotation).norm() < 1e-12);
            assert!((a.pose.translation - b.pose.translation).norm() < 1e-12);
            assert!((a.fov - b.fov).abs() < 1e-12);
        }
        let v: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        assert_eq!(
            v["camera_path"][0]["camera_to_world"]
                .as_array()
                .unwrap()
                .len(),
            16
        );
        assert!((v["seconds"].as_f64().unwrap() - 9.0 / 24.0).abs() < 1e-12);
    }

    #[test]
    fn the_camera_is_nerfstudios_pinhole() {
        let path = sample();
        let cam = path.camera(90.0);
        // tan(45°) = 1: the focal length is half the height.
        assert!((cam.fy() - 45.5).abs() < 1e-9 && (cam.fx() - 45.5).abs() < 1e-9);
        assert_eq!((cam.cx(), cam.cy()), (80.5, 45.5));
        assert!((vertical_fov(cam.fy(), 91) - 90.0).abs() < 1e-9);
    }

    #[test]
    fn keyframes_alone_are_interpolated_to_fps_times_seconds() {
        let text = r#"{"render_width": 64, "render_height": 48, "fps": 10, "seconds": 2,
            "camera_type": "perspective", "is_cycle": true,
            "keyframes": [
              {"matrix": [1,0,0,0, 0,1,0,0, 0,0,1,2, 0,0,0,1], "fov": 50, "aspect": 1.33},
              {"matrix": [[1,0,0,1],[0,1,0,0],[0,0,1,2],[0,0,0,1]], "fov": 70, "aspect": 1.33}
            ]}"#;
        let p = CameraPath::parse(Path::new("k.json"), text, None).unwrap();
        assert_eq!(p.frames.len(), 20);
        assert_eq!(p.keyframes.len(), 2);
        // Cyclic: it ends back at the first keyframe.
        assert!((p.frames[19].pose.translation - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-9);
        assert!((p.frames[0].fov - 50.0).abs() < 1e-12);
        // OpenGL "looking down −z" became OpenCV's +z forward = world −z.
        assert!(
            (p.frames[0].pose.rotation.column(2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12
        );
        let p = CameraPath::parse(Path::new("k.json"), text, Some(5.0)).unwrap();
        assert_eq!((p.frames.len(), p.fps), (10, 5.0));
    }

    #[test]
    fn bad_files_are_errors_naming_the_file_and_field() {
        let check = |text: &str, want: &str| {
            let err = CameraPath::parse(Path::new("bad.json"), text, None)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("bad.json") && err.contains(want),
                "{err} (wanted {want})"
            );
        };
        let head = r#""render_width": 64, "render_height": 48, "fps": 30, "seconds": 1"#;
        check(&format!("{{{head}}}"), "nothing to render");
        check(
            &format!("{{{head}, \"camera_path\": [], \"keyframes\": []}}"),
            "nothing to render",
        );
        check(
            &format!(
                "{{{head}, \"camera_path\": [{{\"camera_to_world\": [1,0,0,0, 0,\"NaN\",0,0, 0,0,1,0, 0,0,0,1], \"fov\": 50}}]}}"
            ),
            "camera_path[0].camera_to_world",
        );
        check(
            &format!(
                "{{{head}, \"camera_path\": [{{\"camera_to_world\": [1,0,0,0, 0,1,0,0, 0,0,1,0], \"fov\": 50}}, {{\"camera_to_world\": [2,0,0,0, 0,2,0,0, 0,0,2,0], \"fov\": 50}}]}}"
            ),
            "camera_path[1].camera_to_world's 3×3 part is not a rotation",
        );
        check(
            &format!(
                "{{{head}, \"camera_path\": [{{\"camera_to_world\": [1,0,0], \"fov\": 50}}]}}"
            ),
            "has 3 numbers",
        );
        check(
            &format!(
                "{{{head}, \"camera_path\": [{{\"camera_to_world\": [1,0,0,0, 0,1,0,0, 0,0,1,0], \"fov\": 200}}]}}"
            ),
            "camera_path[0].fov",
        );
        check(
            r#"{"render_width": 64, "camera_path": [{"camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,0], "fov": 50}]}"#,
            "render_height is missing",
        );
        check(
            &format!("{{{head}, \"camera_type\": \"fisheye\", \"keyframes\": []}}"),
            "fisheye",
        );
        check(r#"{"render_width": 64,"#, "line 1");
        check(
            r#"{"render_width": 64, "render_height": 48, "fps": 30, "keyframes": [{"matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0], "fov": 50}]}"#,
            "seconds",
        );
    }
}
