//! COLMAP's binary encoding (`cameras.bin`, `images.bin`, `points3D.bin`, little-endian).
//!
//! The files come from outside, so the reader trusts nothing: every element count is checked
//! against the bytes that remain (times the smallest size an element can have) *before* anything
//! is allocated, so a corrupt count of 2⁶³ is an error naming the file and offset, not an
//! out-of-memory abort. The whole file is read into memory first; sparse models are at most a
//! few hundred megabytes and a slice cursor is much faster than buffered reads.

use std::collections::BTreeMap;
use std::path::Path;

use super::{ColmapImage, ColmapPoint3D, Point2D, check_param_count};
use crate::fsutil;
use crate::scene::{Camera, CameraModel, SceneError};

/// A bounds-checked little-endian cursor over a file's bytes.
struct ByteReader<'a> {
    path: &'a Path,
    data: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    fn new(path: &'a Path, data: &'a [u8]) -> Self {
        Self { path, data, pos: 0 }
    }

    fn corrupt(&self, message: impl Into<String>) -> SceneError {
        SceneError::Corrupt {
            path: self.path.to_path_buf(),
            offset: self.pos as u64,
            message: message.into(),
        }
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N], SceneError> {
        let bytes = self
            .data
            .get(self.pos..self.pos + N)
            .ok_or_else(|| self.corrupt(format!("file ends inside {what}")))?;
        self.pos += N;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn u8(&mut self, what: &str) -> Result<u8, SceneError> {
        Ok(self.take::<1>(what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, SceneError> {
        Ok(u32::from_le_bytes(self.take(what)?))
    }
    fn i32(&mut self, what: &str) -> Result<i32, SceneError> {
        Ok(i32::from_le_bytes(self.take(what)?))
    }
    fn u64(&mut self, what: &str) -> Result<u64, SceneError> {
        Ok(u64::from_le_bytes(self.take(what)?))
    }
    fn f64(&mut self, what: &str) -> Result<f64, SceneError> {
        Ok(f64::from_le_bytes(self.take(what)?))
    }

    /// Reads an element count and checks that `count × min_element_bytes` bytes remain.
    fn count(&mut self, what: &str, min_element_bytes: usize) -> Result<usize, SceneError> {
        let start = self.pos;
        let count = self.u64(what)?;
        let needed = usize::try_from(count)
            .ok()
            .and_then(|c| c.checked_mul(min_element_bytes));
        match needed {
            Some(needed) if needed <= self.remaining() => Ok(count as usize),
            _ => {
                self.pos = start;
                Err(self.corrupt(format!(
                    "{what} is {count}, but only {} bytes remain (truncated or corrupt file)",
                    self.remaining() - 8
                )))
            }
        }
    }

    /// A NUL-terminated UTF-8 string.
    fn c_string(&mut self, what: &str) -> Result<String, SceneError> {
        let rest = &self.data[self.pos..];
        let len = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or_else(|| self.corrupt(format!("{what} has no terminating NUL byte")))?;
        let text = std::str::from_utf8(&rest[..len])
            .map_err(|_| self.corrupt(format!("{what} is not valid UTF-8")))?
            .to_string();
        self.pos += len + 1;
        Ok(text)
    }

    fn finish(&self) -> Result<(), SceneError> {
        if self.remaining() != 0 {
            return Err(self.corrupt(format!(
                "{} unexpected bytes after the last record",
                self.remaining()
            )));
        }
        Ok(())
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, SceneError> {
    std::fs::read(path).map_err(|e| SceneError::read(path, e))
}

pub fn read_cameras(path: &Path) -> Result<BTreeMap<u32, Camera>, SceneError> {
    parse_cameras(path, &read_bytes(path)?)
}

pub fn read_images(path: &Path) -> Result<Vec<ColmapImage>, SceneError> {
    parse_images(path, &read_bytes(path)?)
}

pub fn read_points3d(path: &Path) -> Result<Vec<ColmapPoint3D>, SceneError> {
    parse_points3d(path, &read_bytes(path)?)
}

/// Smallest camera record: id, model, width, height, and the fewest parameters (3).
const MIN_CAMERA_BYTES: usize = 4 + 4 + 8 + 8 + 3 * 8;
/// Smallest image record: id, qvec, tvec, camera id, an empty name's NUL, a zero point count.
const MIN_IMAGE_BYTES: usize = 4 + 7 * 8 + 4 + 1 + 8;
const POINT2D_BYTES: usize = 8 + 8 + 8;
/// Smallest 3D point record: id, xyz, rgb, error, a zero track length.
const MIN_POINT3D_BYTES: usize = 8 + 3 * 8 + 3 + 8 + 8;
const TRACK_ELEMENT_BYTES: usize = 4 + 4;

/// Parses `cameras.bin` content; `path` only names the file in errors.
pub fn parse_cameras(path: &Path, data: &[u8]) -> Result<BTreeMap<u32, Camera>, SceneError> {
    let mut r = ByteReader::new(path, data);
    let count = r.count("camera count", MIN_CAMERA_BYTES)?;
    let mut cameras = BTreeMap::new();
    for _ in 0..count {
        let record_start = r.pos;
        let id = r.u32("camera id")?;
        let model_id = r.i32("camera model id")?;
        let model = CameraModel::from_colmap_id(model_id).ok_or_else(|| {
            r.pos = record_start + 4;
            r.corrupt(format!("camera {id} has unknown model id {model_id}"))
        })?;
        let width = r.u64("camera width")?;
        let height = r.u64("camera height")?;
        let (Ok(width), Ok(height)) = (u32::try_from(width), u32::try_from(height)) else {
            return Err(r.corrupt(format!(
                "camera {id} has an impossible size {width}×{height}"
            )));
        };
        let params = (0..model.num_params())
            .map(|_| r.f64("camera parameters"))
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
            r.pos = record_start;
            return Err(r.corrupt(format!("camera {id} defined twice")));
        }
    }
    r.finish()?;
    Ok(cameras)
}

/// Parses `images.bin` content.
pub fn parse_images(path: &Path, data: &[u8]) -> Result<Vec<ColmapImage>, SceneError> {
    let mut r = ByteReader::new(path, data);
    let count = r.count("image count", MIN_IMAGE_BYTES)?;
    let mut images = Vec::with_capacity(count);
    for _ in 0..count {
        let id = r.u32("image id")?;
        let mut qvec = [0.0; 4];
        for q in &mut qvec {
            *q = r.f64("image rotation")?;
        }
        let mut tvec = [0.0; 3];
        for t in &mut tvec {
            *t = r.f64("image translation")?;
        }
        let camera_id = r.u32("image camera id")?;
        let name = r.c_string("image name")?;
        let n_points = r.count("2D point count", POINT2D_BYTES)?;
        let mut points2d = Vec::with_capacity(n_points);
        for _ in 0..n_points {
            let x = r.f64("2D point")?;
            let y = r.f64("2D point")?;
            let point3d_id = r.u64("2D point's 3D id")?;
            points2d.push(Point2D {
                xy: [x, y],
                point3d_id,
            });
        }
        images.push(ColmapImage {
            id,
            qvec,
            tvec,
            camera_id,
            name,
            points2d,
        });
    }
    r.finish()?;
    Ok(images)
}

/// Parses `points3D.bin` content.
pub fn parse_points3d(path: &Path, data: &[u8]) -> Result<Vec<ColmapPoint3D>, SceneError> {
    let mut r = ByteReader::new(path, data);
    let count = r.count("point count", MIN_POINT3D_BYTES)?;
    let mut points = Vec::with_capacity(count);
    for _ in 0..count {
        let id = r.u64("point id")?;
        let xyz = [
            r.f64("point position")?,
            r.f64("point position")?,
            r.f64("point position")?,
        ];
        let rgb = [
            r.u8("point colour")?,
            r.u8("point colour")?,
            r.u8("point colour")?,
        ];
        let error = r.f64("point error")?;
        let track_len = r.count("track length", TRACK_ELEMENT_BYTES)?;
        let mut track = Vec::with_capacity(track_len);
        for _ in 0..track_len {
            track.push((r.u32("track image id")?, r.u32("track point index")?));
        }
        points.push(ColmapPoint3D {
            id,
            xyz,
            rgb,
            error,
            track,
        });
    }
    r.finish()?;
    Ok(points)
}

fn put_f64s(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

pub fn encode_cameras(path: &Path, cameras: &BTreeMap<u32, Camera>) -> Result<Vec<u8>, SceneError> {
    let mut out = Vec::with_capacity(8 + cameras.len() * 128);
    out.extend_from_slice(&(cameras.len() as u64).to_le_bytes());
    for camera in cameras.values() {
        check_param_count(path, camera)?;
        out.extend_from_slice(&camera.id.to_le_bytes());
        out.extend_from_slice(&camera.model.colmap_id().to_le_bytes());
        out.extend_from_slice(&u64::from(camera.width).to_le_bytes());
        out.extend_from_slice(&u64::from(camera.height).to_le_bytes());
        put_f64s(&mut out, &camera.params);
    }
    Ok(out)
}

pub fn encode_images(path: &Path, images: &[ColmapImage]) -> Result<Vec<u8>, SceneError> {
    let points: usize = images.iter().map(|i| i.points2d.len()).sum();
    let mut out = Vec::with_capacity(8 + images.len() * 128 + points * POINT2D_BYTES);
    out.extend_from_slice(&(images.len() as u64).to_le_bytes());
    for image in images {
        if image.name.as_bytes().contains(&0) {
            return Err(SceneError::invalid(
                path,
                format!("image name {:?} contains a NUL byte", image.name),
            ));
        }
        out.extend_from_slice(&image.id.to_le_bytes());
        put_f64s(&mut out, &image.qvec);
        put_f64s(&mut out, &image.tvec);
        out.extend_from_slice(&image.camera_id.to_le_bytes());
        out.extend_from_slice(image.name.as_bytes());
        out.push(0);
        out.extend_from_slice(&(image.points2d.len() as u64).to_le_bytes());
        for p in &image.points2d {
            put_f64s(&mut out, &p.xy);
            out.extend_from_slice(&p.point3d_id.to_le_bytes());
        }
    }
    Ok(out)
}

pub fn encode_points3d(points: &[ColmapPoint3D]) -> Vec<u8> {
    let track: usize = points.iter().map(|p| p.track.len()).sum();
    let mut out =
        Vec::with_capacity(8 + points.len() * MIN_POINT3D_BYTES + track * TRACK_ELEMENT_BYTES);
    out.extend_from_slice(&(points.len() as u64).to_le_bytes());
    for p in points {
        out.extend_from_slice(&p.id.to_le_bytes());
        put_f64s(&mut out, &p.xyz);
        out.extend_from_slice(&p.rgb);
        out.extend_from_slice(&p.error.to_le_bytes());
        out.extend_from_slice(&(p.track.len() as u64).to_le_bytes());
        for (image_id, index) in &p.track {
            out.extend_from_slice(&image_id.to_le_bytes());
            out.extend_from_slice(&index.to_le_bytes());
        }
    }
    out
}

pub fn write_cameras(path: &Path, cameras: &BTreeMap<u32, Camera>) -> Result<(), SceneError> {
    Ok(fsutil::write_atomic(path, &encode_cameras(path, cameras)?)?)
}

pub fn write_images(path: &Path, images: &[ColmapImage]) -> Result<(), SceneError> {
    Ok(fsutil::write_atomic(path, &encode_images(path, images)?)?)
}

pub fn write_points3d(path: &Path, points: &[ColmapPoint3D]) -> Result<(), SceneError> {
    Ok(fsutil::write_atomic(path, &encode_points3d(points))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::test_support::sample_model;
    use proptest::prelude::*;

    fn p() -> &'static Path {
        Path::new("sparse/0/model.bin")
    }

    /// Valid encodings of the sample model's three parts, with their parsers.
    type Parser = fn(&[u8]) -> bool;
    fn valid_files() -> Vec<(&'static str, Vec<u8>, Parser)> {
        let m = sample_model();
        vec![
            (
                "cameras",
                encode_cameras(p(), &m.cameras).unwrap(),
                (|d| parse_cameras(p(), d).is_ok()) as Parser,
            ),
            (
                "images",
                encode_images(p(), &m.images).unwrap(),
                (|d| parse_images(p(), d).is_ok()) as Parser,
            ),
            (
                "points3D",
                encode_points3d(&m.points),
                (|d| parse_points3d(p(), d).is_ok()) as Parser,
            ),
        ]
    }

    #[test]
    fn every_truncation_is_an_error_naming_the_file() {
        let mut tried = 0;
        for (part, bytes, _) in valid_files() {
            for len in 0..bytes.len() {
                let cut = &bytes[..len];
                let err = match part {
                    "cameras" => parse_cameras(p(), cut).map(|_| ()),
                    "images" => parse_images(p(), cut).map(|_| ()),
                    _ => parse_points3d(p(), cut).map(|_| ()),
                }
                .expect_err("a truncated file must not parse");
                assert!(err.to_string().contains("model.bin"), "{err}");
                tried += 1;
            }
        }
        println!("fuzz: {tried} truncated inputs tried");
    }

    #[test]
    fn huge_counts_fail_before_allocating() {
        let mut bytes = u64::MAX.to_le_bytes().to_vec();
        bytes.extend_from_slice(&[0; 64]);
        for result in [
            parse_cameras(p(), &bytes).map(|_| ()),
            parse_images(p(), &bytes).map(|_| ()),
            parse_points3d(p(), &bytes).map(|_| ()),
        ] {
            let err = result.unwrap_err().to_string();
            assert!(err.contains("truncated or corrupt"), "{err}");
        }
        // A valid image header followed by an absurd 2D point count.
        let m = sample_model();
        let mut one = m.images[0].clone();
        one.points2d.clear();
        let mut bytes = encode_images(p(), &[one]).unwrap();
        let n = bytes.len();
        bytes[n - 8..].copy_from_slice(&(1u64 << 60).to_le_bytes());
        let err = parse_images(p(), &bytes).unwrap_err().to_string();
        assert!(err.contains("2D point count"), "{err}");
    }

    #[test]
    fn corrupt_fields_are_named() {
        let m = sample_model();
        let mut cams = encode_cameras(p(), &m.cameras).unwrap();
        cams[12..16].copy_from_slice(&77i32.to_le_bytes());
        let err = parse_cameras(p(), &cams).unwrap_err().to_string();
        assert!(
            err.contains("unknown model id 77") && err.contains("byte 12"),
            "{err}"
        );

        let mut images = encode_images(p(), &m.images[..1]).unwrap();
        let name_start = 8 + 4 + 56 + 4;
        images[name_start] = 0xff;
        let err = parse_images(p(), &images).unwrap_err().to_string();
        assert!(err.contains("UTF-8"), "{err}");

        let mut points = encode_points3d(&m.points);
        points.push(0);
        let err = parse_points3d(p(), &points).unwrap_err().to_string();
        assert!(err.contains("unexpected bytes"), "{err}");
    }

    fn runner(cases: u32) -> proptest::test_runner::TestRunner {
        proptest::test_runner::TestRunner::new(ProptestConfig {
            cases,
            failure_persistence: None,
            ..ProptestConfig::default()
        })
    }

    /// Random bytes, often starting with a small plausible count so parsing goes deep.
    #[test]
    fn random_bytes_never_panic() {
        let tried = std::cell::Cell::new(0usize);
        let strategy = (
            0u64..4,
            proptest::collection::vec(any::<u8>(), 0..400),
            any::<bool>(),
        );
        runner(3000)
            .run(&strategy, |(count, body, raw)| {
                let mut bytes = if raw {
                    Vec::new()
                } else {
                    count.to_le_bytes().to_vec()
                };
                bytes.extend_from_slice(&body);
                let _ = parse_cameras(p(), &bytes);
                let _ = parse_images(p(), &bytes);
                let _ = parse_points3d(p(), &bytes);
                tried.set(tried.get() + 3);
                Ok(())
            })
            .unwrap();
        println!("fuzz: {} random-byte inputs tried", tried.get());
    }

    /// Valid files with bytes overwritten, inserted or removed.
    #[test]
    fn mutated_valid_files_never_panic() {
        let files = valid_files();
        let tried = std::cell::Cell::new(0usize);
        let strategy = (
            0usize..3,
            proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..6),
        );
        runner(3000)
            .run(&strategy, |(which, edits)| {
                let (_, mut bytes, parse) = files[which].clone();
                for (at, value, kind) in edits {
                    if bytes.is_empty() {
                        break;
                    }
                    let i = at.index(bytes.len());
                    match kind {
                        0 => bytes[i] = value,
                        1 => bytes.insert(i, value),
                        _ => {
                            bytes.remove(i);
                        }
                    }
                }
                let _ = parse(&bytes);
                tried.set(tried.get() + 1);
                Ok(())
            })
            .unwrap();
        println!("fuzz: {} mutated inputs tried", tried.get());
    }
}
