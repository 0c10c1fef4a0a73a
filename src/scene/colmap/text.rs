//! COLMAP's text encoding (`cameras.txt`, `images.txt`, `points3D.txt`), read and written
//! exactly as COLMAP does: `#` comment lines, one line per camera and per point, and two lines
//! per image (the pose line, then the 2D-point line, which may be empty and is therefore read
//! positionally, never skipped as blank).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

use super::{ColmapImage, ColmapPoint3D, INVALID_POINT3D_ID, Point2D, check_param_count};
use crate::fsutil;
use crate::scene::{Camera, CameraModel, SceneError};

fn read_text(path: &Path) -> Result<String, SceneError> {
    std::fs::read_to_string(path).map_err(|e| SceneError::read(path, e))
}

fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

/// Parses one token, naming the file, line and field when it is not a `T`.
fn parse<T: FromStr>(token: &str, path: &Path, line: usize, what: &str) -> Result<T, SceneError> {
    token.parse().map_err(|_| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message: format!("{what} `{token}` is not a valid number"),
    })
}

fn parse_error(path: &Path, line: usize, message: impl Into<String>) -> SceneError {
    SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

pub fn read_cameras(path: &Path) -> Result<BTreeMap<u32, Camera>, SceneError> {
    let text = read_text(path)?;
    let mut cameras = BTreeMap::new();
    for (index, line) in text.lines().enumerate() {
        let line_no = index + 1;
        if is_skippable(line) {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() < 4 {
            return Err(parse_error(
                path,
                line_no,
                "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...",
            ));
        }
        let id: u32 = parse(tokens[0], path, line_no, "camera id")?;
        let model = CameraModel::from_colmap_name(tokens[1]).ok_or_else(|| {
            parse_error(
                path,
                line_no,
                format!("unknown camera model `{}`", tokens[1]),
            )
        })?;
        let width: u32 = parse(tokens[2], path, line_no, "width")?;
        let height: u32 = parse(tokens[3], path, line_no, "height")?;
        let params = tokens[4..]
            .iter()
            .map(|t| parse::<f64>(t, path, line_no, "camera parameter"))
            .collect::<Result<Vec<_>, _>>()?;
        let camera = Camera {
            id,
            model,
            width,
            height,
            params,
        };
        check_param_count(path, &camera)?;
        if cameras.insert(id, camera).is_some() {
            return Err(parse_error(
                path,
                line_no,
                format!("camera {id} defined twice"),
            ));
        }
    }
    Ok(cameras)
}

pub fn read_images(path: &Path) -> Result<Vec<ColmapImage>, SceneError> {
    let text = read_text(path)?;
    let mut images = Vec::new();
    let mut lines = text.lines().enumerate();
    while let Some((index, line)) = lines.next() {
        let line_no = index + 1;
        if is_skippable(line) {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() < 10 {
            return Err(parse_error(
                path,
                line_no,
                "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME",
            ));
        }
        let id: u32 = parse(tokens[0], path, line_no, "image id")?;
        let mut pose = [0.0; 7];
        for (slot, token) in pose.iter_mut().zip(&tokens[1..8]) {
            *slot = parse(token, path, line_no, "pose value")?;
        }
        let camera_id: u32 = parse(tokens[8], path, line_no, "camera id")?;
        let name = tokens[9..].join(" ");
        let points2d = match lines.next() {
            Some((index, points_line)) => parse_points2d(points_line, path, index + 1)?,
            None => Vec::new(),
        };
        images.push(ColmapImage {
            id,
            qvec: [pose[0], pose[1], pose[2], pose[3]],
            tvec: [pose[4], pose[5], pose[6]],
            camera_id,
            name,
            points2d,
        });
    }
    Ok(images)
}

fn parse_points2d(line: &str, path: &Path, line_no: usize) -> Result<Vec<Point2D>, SceneError> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    if tokens.len() % 3 != 0 {
        return Err(parse_error(
            path,
            line_no,
            format!(
                "2D points line has {} values, not a multiple of 3 (X Y POINT3D_ID)",
                tokens.len()
            ),
        ));
    }
    tokens
        .chunks_exact(3)
        .map(|t| {
            let x = parse(t[0], path, line_no, "2D point x")?;
            let y = parse(t[1], path, line_no, "2D point y")?;
            let id: i64 = parse(t[2], path, line_no, "3D point id")?;
            let point3d_id = match id {
                -1 => INVALID_POINT3D_ID,
                id if id >= 0 => id as u64,
                _ => return Err(parse_error(path, line_no, format!("3D point id {id} < -1"))),
            };
            Ok(Point2D {
                xy: [x, y],
                point3d_id,
            })
        })
        .collect()
}

pub fn read_points3d(path: &Path) -> Result<Vec<ColmapPoint3D>, SceneError> {
    let text = read_text(path)?;
    let mut points = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let line_no = index + 1;
        if is_skippable(line) {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() < 8 || (tokens.len() - 8) % 2 != 0 {
            return Err(parse_error(
                path,
                line_no,
                "expected POINT3D_ID X Y Z R G B ERROR then (IMAGE_ID POINT2D_IDX) pairs",
            ));
        }
        let id: u64 = parse(tokens[0], path, line_no, "point id")?;
        let mut xyz = [0.0; 3];
        for (slot, token) in xyz.iter_mut().zip(&tokens[1..4]) {
            *slot = parse(token, path, line_no, "coordinate")?;
        }
        let mut rgb = [0u8; 3];
        for (slot, token) in rgb.iter_mut().zip(&tokens[4..7]) {
            *slot = parse(token, path, line_no, "colour")?;
        }
        let error = parse(tokens[7], path, line_no, "error")?;
        let track = tokens[8..]
            .chunks_exact(2)
            .map(|t| {
                Ok((
                    parse(t[0], path, line_no, "track image id")?,
                    parse(t[1], path, line_no, "track point index")?,
                ))
            })
            .collect::<Result<Vec<_>, SceneError>>()?;
        points.push(ColmapPoint3D {
            id,
            xyz,
            rgb,
            error,
            track,
        });
    }
    Ok(points)
}

pub fn write_cameras(path: &Path, cameras: &BTreeMap<u32, Camera>) -> Result<(), SceneError> {
    let mut out = String::new();
    out.push_str("# Camera list with one line of data per camera:\n");
    out.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let _ = writeln!(out, "# Number of cameras: {}", cameras.len());
    for camera in cameras.values() {
        check_param_count(path, camera)?;
        let _ = write!(
            out,
            "{} {} {} {}",
            camera.id,
            camera.model.colmap_name(),
            camera.width,
            camera.height
        );
        for p in &camera.params {
            let _ = write!(out, " {p}");
        }
        out.push('\n');
    }
    Ok(fsutil::write_atomic(path, out.as_bytes())?)
}

pub fn write_images(path: &Path, images: &[ColmapImage]) -> Result<(), SceneError> {
    let observations: usize = images.iter().map(|i| i.points2d.len()).sum();
    let mean = if images.is_empty() {
        0.0
    } else {
        observations as f64 / images.len() as f64
    };
    let mut out = String::new();
    out.push_str("# Image list with two lines of data per image:\n");
    out.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    out.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    let _ = writeln!(
        out,
        "# Number of images: {}, mean observations per image: {mean}",
        images.len()
    );
    for image in images {
        let [qw, qx, qy, qz] = image.qvec;
        let [tx, ty, tz] = image.tvec;
        let _ = writeln!(
            out,
            "{} {qw} {qx} {qy} {qz} {tx} {ty} {tz} {} {}",
            image.id, image.camera_id, image.name
        );
        let mut first = true;
        for p in &image.points2d {
            if !first {
                out.push(' ');
            }
            first = false;
            let id = if p.point3d_id == INVALID_POINT3D_ID {
                -1i128
            } else {
                p.point3d_id as i128
            };
            let _ = write!(out, "{} {} {id}", p.xy[0], p.xy[1]);
        }
        out.push('\n');
    }
    Ok(fsutil::write_atomic(path, out.as_bytes())?)
}

pub fn write_points3d(path: &Path, points: &[ColmapPoint3D]) -> Result<(), SceneError> {
    let track_total: usize = points.iter().map(|p| p.track.len()).sum();
    let mean = if points.is_empty() {
        0.0
    } else {
        track_total as f64 / points.len() as f64
    };
    let mut out = String::new();
    out.push_str("# 3D point list with one line of data per point:\n");
    out.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    let _ = writeln!(
        out,
        "# Number of points: {}, mean track length: {mean}",
        points.len()
    );
    for p in points {
        let [x, y, z] = p.xyz;
        let [r, g, b] = p.rgb;
        let _ = write!(out, "{} {x} {y} {z} {r} {g} {b} {}", p.id, p.error);
        for (image_id, index) in &p.track {
            let _ = write!(out, " {image_id} {index}");
        }
        out.push('\n');
    }
    Ok(fsutil::write_atomic(path, out.as_bytes())?)
}
