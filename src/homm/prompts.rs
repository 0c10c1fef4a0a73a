//! The prompt file: what the user marks on one source view.
//!
//! Format (JSON):
//!
//! ```json
//! {
//!   "view": "IMG_0042.png",
//!   "objects": [
//!     {"box": [x0, y0, x1, y1], "polygon": [[x, y], ...], "points": [[x, y], ...]}
//!   ],
//!   "keep_points": [[x, y], ...]
//! }
//! ```
//!
//! * `view`: the image file name of the source view (as in the scene's image folder).
//! * `objects`: one entry per object to remove (K ≥ 1). Each key is optional but an object needs
//!   at least one: `box` = corners in pixels (x right, y down, `x0 < x1`, `y0 < y1`), `polygon` =
//!   at least three vertices outlining the object, `points` = pixels on the object.
//! * `keep_points` (optional): pixels that must not be removed (background), shared by all objects.
//!
//! Coordinates are continuous pixel coordinates of the source image (the centre of the top-left
//! pixel is (0.5, 0.5)). Errors name the file and the offending field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::image::{Mask, rasterize_polygon};
use crate::models::segmenter::SegmentPrompt;

/// One object's prompt.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectPrompt {
    #[serde(rename = "box", default, skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polygon: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<[f64; 2]>,
}

/// The whole prompt file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prompts {
    pub view: String,
    pub objects: Vec<ObjectPrompt>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keep_points: Vec<[f64; 2]>,
}

#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    #[error("cannot read prompt file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("prompt file {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("prompt file {origin}: `{field}` {problem}")]
    Field {
        origin: String,
        field: String,
        problem: String,
    },
}

impl Prompts {
    pub fn load(path: &Path) -> Result<Self, PromptError> {
        let text = std::fs::read_to_string(path).map_err(|source| PromptError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// The prompt file's text (pretty JSON, keys as documented above, empty optional keys left
    /// out); `from_json` reads it back (see the module header for how exactly).
    pub fn to_json(&self) -> String {
        // Plain data (strings, finite-or-not f64 arrays, vectors): serialising cannot fail, and a
        // non-finite value is written as `null`, which `from_json` then rejects, naming the field.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// Writes the prompt file to `path` atomically (temporary name, then rename).
    pub fn save(&self, path: &Path) -> Result<(), crate::fsutil::WriteError> {
        crate::fsutil::write_atomic(path, self.to_json().as_bytes())
    }

    /// Parses and validates; `origin` names the source in errors.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, PromptError> {
        let prompts: Prompts = serde_json::from_str(text).map_err(|e| PromptError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        prompts.validate(origin, None)?;
        Ok(prompts)
    }

    /// Checks the structure and, when `size` is given, that coordinates lie in the image.
    pub fn validate(&self, origin: &str, size: Option<(u32, u32)>) -> Result<(), PromptError> {
        let bad = |field: String, problem: &str| PromptError::Field {
            origin: origin.to_string(),
            field,
            problem: problem.to_string(),
        };
        if self.view.trim().is_empty() {
            return Err(bad("view".into(), "is empty"));
        }
        if self.objects.is_empty() {
            return Err(bad("objects".into(), "is empty: give at least one object"));
        }
        let in_image = |p: [f64; 2]| {
            p.iter().all(|v| v.is_finite())
                && size.is_none_or(|(w, h)| {
                    p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= w as f64 && p[1] <= h as f64
                })
        };
        let outside = if size.is_some() {
            "is not a finite point inside the image"
        } else {
            "is not finite"
        };
        for (k, o) in self.objects.iter().enumerate() {
            if o.bbox.is_none() && o.polygon.is_empty() && o.points.is_empty() {
                return Err(bad(
                    format!("objects[{k}]"),
                    "has none of box, polygon, points",
                ));
            }
            if let Some(b) = o.bbox {
                if !(in_image([b[0], b[1]]) && in_image([b[2], b[3]])) {
                    return Err(bad(format!("objects[{k}].box"), outside));
                }
                if b[2] <= b[0] || b[3] <= b[1] {
                    return Err(bad(
                        format!("objects[{k}].box"),
                        "must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1",
                    ));
                }
            }
            if !o.polygon.is_empty() && o.polygon.len() < 3 {
                return Err(bad(
                    format!("objects[{k}].polygon"),
                    "needs at least 3 vertices",
                ));
            }
            for (i, &p) in o.polygon.iter().enumerate() {
                if !in_image(p) {
                    return Err(bad(format!("objects[{k}].polygon[{i}]"), outside));
                }
            }
            for (i, &p) in o.points.iter().enumerate() {
                if !in_image(p) {
                    return Err(bad(format!("objects[{k}].points[{i}]"), outside));
                }
            }
        }
        for (i, &p) in self.keep_points.iter().enumerate() {
            if !in_image(p) {
                return Err(bad(format!("keep_points[{i}]"), outside));
            }
        }
        Ok(())
    }

    /// The segmenter prompt of object `k` on a `w × h` source image: points positive, keep points
    /// negative, the box as is, the polygon rasterised into the coarse mask.
    pub fn segment_prompt(&self, k: usize, w: u32, h: u32) -> SegmentPrompt {
        let o = &self.objects[k];
        let pt = |p: &[f64; 2]| [p[0] as f32, p[1] as f32];
        SegmentPrompt {
            positive: o.points.iter().map(pt).collect(),
            negative: self.keep_points.iter().map(pt).collect(),
            bbox: o.bbox.map(|b| b.map(|v| v as f32)),
            coarse: (!o.polygon.is_empty()).then(|| rasterize_polygon(&o.polygon, w, h)),
        }
    }

    /// What the user's marks alone say about object `k` (polygon, else box, else nothing): the
    /// fallback when the segmenter returns nothing on the source view.
    pub fn marked_region(&self, k: usize, w: u32, h: u32) -> Mask {
        let o = &self.objects[k];
        if !o.polygon.is_empty() {
            rasterize_polygon(&o.polygon, w, h)
        } else if let Some(b) = o.bbox {
            Mask::from_fn(w, h, |x, y| {
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                cx >= b[0] && cx <= b[2] && cy >= b[1] && cy <= b[3]
            })
        } else {
            Mask::new(w, h)
        }
    }
}

impl ObjectPrompt {
    /// What a user would click for an object given as a mask: its box and up to three interior
    /// points (the centroid and two points left and right of it, a fifth of the box width away,
    /// each kept only if it lies two pixels inside the mask). `None` for an empty mask.
    pub fn from_mask(mask: &Mask) -> Option<Self> {
        let b = mask.bounding_box()?;
        let inner = mask.eroded(2);
        let source = if inner.is_empty() { mask } else { &inner };
        let (cx, cy) = source.centroid()?;
        let points = [0.0, -0.2, 0.2]
            .iter()
            .map(|dx| (cx + dx * b.width() as f64, cy))
            .filter(|&(x, y)| source.get(x.round() as i64, y.round() as i64))
            .map(|(x, y)| [x + 0.5, y + 0.5])
            .collect();
        Some(Self {
            bbox: Some([
                b.x0 as f64,
                b.y0 as f64,
                b.x1 as f64 + 1.0,
                b.y1 as f64 + 1.0,
            ]),
            polygon: Vec::new(),
            points,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_format() {
        let p = Prompts::from_json(
            r#"{"view": "a.png", "objects": [{"box": [1, 2, 30, 40], "points": [[5, 6]]},
                {"polygon": [[0,0],[10,0],[10,10]]}], "keep_points": [[50, 50]]}"#,
            "t.json",
        )
        .unwrap();
        assert_eq!(p.objects.len(), 2);
        assert_eq!(p.objects[0].bbox, Some([1.0, 2.0, 30.0, 40.0]));
        let sp = p.segment_prompt(1, 20, 20);
        // Triangle below the diagonal: half of the 10×10 square, minus the diagonal pixels.
        let n = sp.coarse.unwrap().count();
        assert!((40..=55).contains(&n), "{n}");
        assert_eq!(p.segment_prompt(0, 64, 64).negative, vec![[50.0, 50.0]]);
    }

    #[test]
    fn written_files_read_back_equal() {
        let p = Prompts {
            view: "IMG 0042.png".into(),
            objects: vec![
                ObjectPrompt {
                    bbox: Some([10.25, 5.5, 600.125, 400.0]),
                    polygon: Vec::new(),
                    points: vec![[100.5, 200.5], [0.25, 333.33]],
                },
                ObjectPrompt {
                    bbox: None,
                    polygon: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
                    points: Vec::new(),
                },
            ],
            keep_points: vec![[50.0, 50.0]],
        };
        let text = p.to_json();
        assert_eq!(Prompts::from_json(&text, "t").unwrap(), p);
        // Empty optional keys are left out, as a hand-written file would.
        assert!(
            !text.contains("polygon\": []") && text.contains("\"box\""),
            "{text}"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prompts.json");
        p.save(&path).unwrap();
        assert_eq!(Prompts::load(&path).unwrap(), p);
    }

    /// `x[2]`, `x[3]` are the box's far corner (made larger than the near one).
    fn prompts_from(x: &[f64], k: usize, keep: Vec<(f64, f64)>) -> Prompts {
        let objects = (0..k)
            .map(|i| ObjectPrompt {
                bbox: (i % 2 == 0).then(|| [x[0], x[1], x[2], x[3]]),
                polygon: Vec::new(),
                points: vec![[x[4], x[5]]],
            })
            .collect();
        Prompts {
            view: format!("v{k}.png"),
            objects,
            keep_points: keep.into_iter().map(|(a, b)| [a, b]).collect(),
        }
    }

    fn coordinates(p: &Prompts) -> Vec<f64> {
        let mut v: Vec<f64> = p.keep_points.iter().flatten().copied().collect();
        for o in &p.objects {
            v.extend(o.bbox.iter().flatten());
            v.extend(o.points.iter().flatten());
        }
        v
    }

    proptest::proptest! {
        /// Hundredths of a pixel, as the page writes them: read back exactly.
        #[test]
        fn round_trip_is_exact_for_page_coordinates(
            x in proptest::collection::vec(0u32..500_000, 6),
            k in 1usize..4,
            keep in proptest::collection::vec((0u32..500_000, 0u32..500_000), 0..3),
        ) {
            let mut x = x;
            x[2] += x[0] + 1;
            x[3] += x[1] + 1;
            let x: Vec<f64> = x.iter().map(|&v| v as f64 / 100.0).collect();
            let keep = keep.into_iter().map(|(a, b)| (a as f64 / 100.0, b as f64 / 100.0)).collect();
            let p = prompts_from(&x, k, keep);
            proptest::prop_assert_eq!(Prompts::from_json(&p.to_json(), "t").unwrap(), p);
        }

        /// Any f64: the same structure, every coordinate within a unit in the last place.
        #[test]
        fn round_trip_keeps_any_coordinate_to_the_last_place(
            x in proptest::collection::vec(0.0f64..5000.0, 6),
            k in 1usize..4,
            keep in proptest::collection::vec((0.0f64..5000.0, 0.0f64..5000.0), 0..3),
        ) {
            let mut x = x;
            x[2] += x[0] + 1e-3;
            x[3] += x[1] + 1e-3;
            let p = prompts_from(&x, k, keep);
            let back = Prompts::from_json(&p.to_json(), "t").unwrap();
            proptest::prop_assert_eq!(&back.view, &p.view);
            proptest::prop_assert_eq!(back.objects.len(), p.objects.len());
            let (a, b) = (coordinates(&p), coordinates(&back));
            proptest::prop_assert_eq!(a.len(), b.len());
            for (u, v) in a.iter().zip(&b) {
                proptest::prop_assert!((u - v).abs() <= u.abs() * f64::EPSILON, "{} vs {}", u, v);
            }
        }
    }

    #[test]
    fn prompt_from_mask_boxes_the_mask_and_clicks_inside() {
        let m = Mask::from_fn(60, 40, |x, y| (10..50).contains(&x) && (5..30).contains(&y));
        let o = ObjectPrompt::from_mask(&m).unwrap();
        assert_eq!(o.bbox, Some([10.0, 5.0, 50.0, 30.0]));
        assert_eq!(o.points.len(), 3);
        assert!(o.points.iter().all(|p| m.get(p[0] as i64, p[1] as i64)));
        assert!(ObjectPrompt::from_mask(&Mask::new(5, 5)).is_none());
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let cases = [
            (r#"{"view": "a.png", "objects": [{}]}"#, "objects[0]"),
            (
                r#"{"view": "a.png", "objects": [{"box": [5, 5, 1, 9]}]}"#,
                "objects[0].box",
            ),
            (
                r#"{"view": "a.png", "objects": [{"polygon": [[0,0],[1,1]]}]}"#,
                "objects[0].polygon",
            ),
            (r#"{"view": "a.png", "objects": []}"#, "objects"),
            (
                r#"{"view": "a.png", "objects": [{"pointz": [[1,1]]}]}"#,
                "pointz",
            ),
        ];
        for (text, field) in cases {
            let err = Prompts::from_json(text, "my_prompts.json")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("my_prompts.json") && err.contains(field),
                "{err}"
            );
        }
        let p = Prompts::from_json(
            r#"{"view": "a.png", "objects": [{"points": [[100, 5]]}]}"#,
            "f",
        )
        .unwrap();
        let err = p.validate("f", Some((50, 50))).unwrap_err().to_string();
        assert!(err.contains("objects[0].points[0]"), "{err}");
    }
}
