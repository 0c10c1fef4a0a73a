//! A binary mask: one boolean per pixel, `true` = "this pixel belongs to an object to remove".
//!
//! Stored row-major as `Vec<bool>` so that set operations, IoU and bounding boxes are plain loops,
//! and conversions to and from 8-bit images happen only at the file boundary (0/255 on disk, any
//! value above 127 read as set).

use serde::{Deserialize, Serialize};

/// A boolean mask of `width × height` pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<bool>,
}

/// An inclusive pixel rectangle: `x0..=x1`, `y0..=y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoundingBox {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl BoundingBox {
    pub fn width(&self) -> u32 {
        self.x1 - self.x0 + 1
    }
    pub fn height(&self) -> u32 {
        self.y1 - self.y0 + 1
    }
    pub fn area(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }
    /// The box's outer pixel edges `[x0, y0, x1 + 1, y1 + 1]`, as a segmenter's box prompt
    /// takes it.
    pub fn prompt_box(&self) -> [f32; 4] {
        [
            self.x0 as f32,
            self.y0 as f32,
            self.x1 as f32 + 1.0,
            self.y1 as f32 + 1.0,
        ]
    }
}

impl Mask {
    /// An all-false mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![false; width as usize * height as usize],
        }
    }

    /// Builds a mask from row-major booleans; `None` when the length does not match.
    pub fn from_vec(width: u32, height: u32, data: Vec<bool>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Self {
            width,
            height,
            data,
        })
    }

    /// Builds a mask by evaluating `f(x, y)` at every pixel.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> bool) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Reads an 8-bit image: values above 127 are set, except in a 0/1 image (some datasets
    /// store labels as raw 0/1 bytes), where 1 is set; otherwise such a mask would read as empty.
    pub fn from_gray(gray: &::image::GrayImage) -> Self {
        let max = gray.as_raw().iter().copied().max().unwrap_or(0);
        let threshold = if max == 1 { 0 } else { 127 };
        Self {
            width: gray.width(),
            height: gray.height(),
            data: gray.as_raw().iter().map(|&v| v > threshold).collect(),
        }
    }

    /// 0/255 image of the mask.
    pub fn to_gray(&self) -> ::image::GrayImage {
        let raw = self.data.iter().map(|&b| if b { 255 } else { 0 }).collect();
        ::image::GrayImage::from_raw(self.width, self.height, raw)
            .expect("mask buffer length matches its size")
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    pub fn as_slice(&self) -> &[bool] {
        &self.data
    }
    pub fn as_mut_slice(&mut self) -> &mut [bool] {
        &mut self.data
    }

    /// The value at (x, y); out-of-bounds reads are `false`.
    pub fn get(&self, x: i64, y: i64) -> bool {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return false;
        }
        self.data[y as usize * self.width as usize + x as usize]
    }

    pub fn set(&mut self, x: u32, y: u32, value: bool) {
        let i = y as usize * self.width as usize + x as usize;
        self.data[i] = value;
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    pub fn is_empty(&self) -> bool {
        !self.data.iter().any(|&b| b)
    }

    /// Fraction of the image that is set.
    pub fn coverage(&self) -> f64 {
        if self.data.is_empty() {
            0.0
        } else {
            self.count() as f64 / self.data.len() as f64
        }
    }

    /// Tight bounding box of the set pixels, `None` when empty.
    pub fn bounding_box(&self) -> Option<BoundingBox> {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
        let mut any = false;
        for y in 0..self.height {
            let row = &self.data[(y * self.width) as usize..((y + 1) * self.width) as usize];
            for (x, &b) in row.iter().enumerate() {
                if b {
                    any = true;
                    let x = x as u32;
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
        any.then_some(BoundingBox { x0, y0, x1, y1 })
    }

    /// Centroid (mean x, mean y) of the set pixels, `None` when empty.
    pub fn centroid(&self) -> Option<(f64, f64)> {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for (i, &b) in self.data.iter().enumerate() {
            if b {
                sx += (i % self.width as usize) as f64;
                sy += (i / self.width as usize) as f64;
                n += 1;
            }
        }
        (n > 0).then(|| (sx / n as f64, sy / n as f64))
    }

    /// Pixel-wise OR. Panics if sizes differ (callers check sizes at the input boundary).
    pub fn union(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a || b)
    }

    /// Pixel-wise AND.
    pub fn intersection(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a && b)
    }

    /// Pixel-wise `self AND NOT other`.
    pub fn difference(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a && !b)
    }

    /// Pixel-wise NOT.
    pub fn inverted(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&b| !b).collect(),
        }
    }

    fn zip(&self, other: &Mask, op: impl Fn(bool, bool) -> bool) -> Mask {
        assert_eq!(
            self.dimensions(),
            other.dimensions(),
            "mask sizes must match"
        );
        Mask {
            width: self.width,
            height: self.height,
            data: self
                .data
                .iter()
                .zip(&other.data)
                .map(|(&a, &b)| op(a, b))
                .collect(),
        }
    }

    /// Intersection over union. Two empty masks agree perfectly (IoU 1), which is what a view where
    /// the object is truly absent should score.
    pub fn iou(&self, other: &Mask) -> f64 {
        assert_eq!(
            self.dimensions(),
            other.dimensions(),
            "mask sizes must match"
        );
        let (mut inter, mut uni) = (0usize, 0usize);
        for (&a, &b) in self.data.iter().zip(&other.data) {
            inter += (a && b) as usize;
            uni += (a || b) as usize;
        }
        if uni == 0 {
            1.0
        } else {
            inter as f64 / uni as f64
        }
    }

    /// Square-kernel dilation by `radius` pixels (a (2r+1)² structuring element), done as two
    /// separable passes so large radii stay cheap.
    pub fn dilated(&self, radius: u32) -> Mask {
        self.morph(radius, true)
    }

    /// Square-kernel erosion by `radius` pixels.
    pub fn eroded(&self, radius: u32) -> Mask {
        self.morph(radius, false)
    }

    fn morph(&self, radius: u32, dilate: bool) -> Mask {
        if radius == 0 {
            return self.clone();
        }
        let (w, h, r) = (self.width as usize, self.height as usize, radius as usize);
        let pass = |src: &[bool], horizontal: bool| -> Vec<bool> {
            let mut out = vec![false; src.len()];
            let (len, lines) = if horizontal { (w, h) } else { (h, w) };
            let idx = |line: usize, i: usize| {
                if horizontal {
                    line * w + i
                } else {
                    i * w + line
                }
            };
            for line in 0..lines {
                // Running count of set pixels in the window keeps each pass linear in the image size.
                let mut count = 0usize;
                let mut window = 0usize;
                for i in 0..len.min(r + 1) {
                    count += src[idx(line, i)] as usize;
                    window += 1;
                }
                for i in 0..len {
                    // Outside the image counts as unset for dilation and as set for erosion, so
                    // erosion does not eat masks touching the border.
                    let full = 2 * r + 1;
                    out[idx(line, i)] = if dilate {
                        count > 0
                    } else {
                        count + (full - window) == full
                    };
                    if i + r + 1 < len {
                        count += src[idx(line, i + r + 1)] as usize;
                        window += 1;
                    }
                    if i >= r {
                        count -= src[idx(line, i - r)] as usize;
                        window -= 1;
                    }
                }
            }
            out
        };
        let horizontal = pass(&self.data, true);
        Mask {
            width: self.width,
            height: self.height,
            data: pass(&horizontal, false),
        }
    }
}

/// Pixels whose centre lies inside the polygon (even-odd rule).
pub fn rasterize_polygon(poly: &[[f64; 2]], w: u32, h: u32) -> Mask {
    Mask::from_fn(w, h, |x, y| {
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        let mut inside = false;
        let mut j = poly.len() - 1;
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[j]);
            if (a[1] > py) != (b[1] > py) && px < (b[0] - a[0]) * (py - a[1]) / (b[1] - a[1]) + a[0]
            {
                inside = !inside;
            }
            j = i;
        }
        inside
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(w: u32, h: u32, x0: u32, y0: u32, x1: u32, y1: u32) -> Mask {
        Mask::from_fn(w, h, |x, y| x >= x0 && x <= x1 && y >= y0 && y <= y1)
    }

    #[test]
    fn iou_of_overlapping_squares() {
        let a = square(10, 10, 0, 0, 3, 3); // 16 px
        let b = square(10, 10, 2, 2, 5, 5); // 16 px, overlap 2×2 = 4
        assert!((a.iou(&b) - 4.0 / 28.0).abs() < 1e-12);
        assert_eq!(a.iou(&a), 1.0);
        assert_eq!(Mask::new(4, 4).iou(&Mask::new(4, 4)), 1.0);
        assert_eq!(a.iou(&Mask::new(10, 10)), 0.0);
    }

    #[test]
    fn bounding_box_and_centroid() {
        let m = square(20, 10, 3, 2, 7, 4);
        assert_eq!(
            m.bounding_box(),
            Some(BoundingBox {
                x0: 3,
                y0: 2,
                x1: 7,
                y1: 4
            })
        );
        assert_eq!(m.centroid(), Some((5.0, 3.0)));
        assert_eq!(Mask::new(3, 3).bounding_box(), None);
    }

    #[test]
    fn dilation_and_erosion_match_brute_force() {
        let m = Mask::from_fn(17, 13, |x, y| (x * 7 + y * 3) % 11 == 0 || (x > 8 && y > 6));
        for r in 0..4 {
            let d = m.dilated(r);
            let e = m.eroded(r);
            for y in 0..13i64 {
                for x in 0..17i64 {
                    let r = r as i64;
                    let mut any = false;
                    let mut all = true;
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (xx, yy) = (x + dx, y + dy);
                            let inside = xx >= 0 && yy >= 0 && xx < 17 && yy < 13;
                            let v = m.get(xx, yy);
                            any |= v;
                            all &= v || !inside;
                        }
                    }
                    assert_eq!(d.get(x, y), any, "dilate r={r} at {x},{y}");
                    assert_eq!(e.get(x, y), all, "erode r={r} at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn zero_one_labels_read_as_set() {
        let gray = ::image::GrayImage::from_fn(4, 3, |x, _| ::image::Luma([(x % 2) as u8]));
        let m = Mask::from_gray(&gray);
        assert_eq!(m.count(), 6);
        assert!(m.get(1, 0) && !m.get(0, 0));
        let faint = ::image::GrayImage::from_fn(4, 3, |x, _| {
            ::image::Luma([if x == 0 { 100 } else { 200 }])
        });
        assert_eq!(
            Mask::from_gray(&faint).count(),
            9,
            "0/255-style masks keep the 127 threshold"
        );
    }

    #[test]
    fn gray_round_trip() {
        let m = square(9, 7, 1, 1, 4, 5);
        assert_eq!(Mask::from_gray(&m.to_gray()), m);
    }
}
