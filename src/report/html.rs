//! `report.html`: the page a person opens after `homer remove`, `homer train` or `homer demo`.
//!
//! Self-contained and offline: one HTML file with inline CSS, inline SVG plots (drawn by
//! `plotters`' SVG backend, which lays text out without system fonts) and no script beyond an
//! optional image check; images are thumbnails written next to it under `report_files/` and
//! referenced by relative paths, so the folder can be moved or zipped as a whole. Sections, in
//! order, as given: the metric table, per-stage timings, training curves, image grids (per view:
//! input / mask overlay / inpainted; per test view: render / ground truth), and the run's MP4
//! videos (HTML5 `<video>`, linked where they lie in the run's folder), or an animated GIF of
//! camera-path frames where no video was written.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::plot::PlotError;
use crate::fsutil::{self, WriteError};
use crate::image::io::to_rgb8;
use crate::image::{ImageIoError, Mask, RgbImage};
use crate::report::StageTiming;

/// Thumbnails are at most this wide (height follows the aspect ratio).
const THUMB_WIDTH: u32 = 256;
/// Folder (next to the HTML) that holds the page's images.
pub const FILES_DIR: &str = "report_files";

#[derive(Debug, thiserror::Error)]
pub enum HtmlError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Image(#[from] ImageIoError),
    #[error("encoding {path}: {message}")]
    Encode { path: PathBuf, message: String },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// One named series of a plot: (x, y) points.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

enum Section {
    Table {
        title: String,
        header: Vec<String>,
        rows: Vec<Vec<String>>,
    },
    Plots {
        title: String,
        svgs: Vec<String>,
    },
    Grid {
        title: String,
        columns: Vec<String>,
        /// (row label, relative image paths)
        rows: Vec<(String, Vec<String>)>,
    },
    Animation {
        title: String,
        path: String,
        frames: usize,
    },
    Video {
        title: String,
        /// Relative to the page (or absolute when the video is outside its folder).
        src: String,
        caption: String,
    },
    Text(String),
}

/// Builds a report page in `dir` (the command's output folder).
pub struct Report {
    dir: PathBuf,
    title: String,
    sections: Vec<Section>,
    images: usize,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A metric value for a table cell ("—" when absent).
pub fn cell(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        Some(x) => format!("{x}"),
        None => "—".into(),
    }
}

/// `img` with `mask` tinted red (half transparent) and its outline drawn, for the overlays.
pub fn mask_overlay(img: &RgbImage, mask: &Mask) -> RgbImage {
    let (w, h) = img.dimensions();
    let same_size = mask.dimensions() == (w, h);
    RgbImage::from_fn(w, h, |x, y| {
        let p = img.get_pixel(x, y).0;
        let (xi, yi) = (x as i64, y as i64);
        if !same_size || !mask.get(xi, yi) {
            return ::image::Rgb(p);
        }
        let inner = mask.get(xi - 1, yi)
            && mask.get(xi + 1, yi)
            && mask.get(xi, yi - 1)
            && mask.get(xi, yi + 1);
        if inner {
            ::image::Rgb([0.5 * p[0] + 0.5, 0.5 * p[1], 0.5 * p[2]])
        } else {
            ::image::Rgb([1.0, 0.1, 0.1])
        }
    })
}

fn thumbnail(img: &RgbImage) -> ::image::RgbImage {
    let rgb = to_rgb8(img);
    if rgb.width() <= THUMB_WIDTH {
        return rgb;
    }
    let h = ((rgb.height() as f64 * THUMB_WIDTH as f64 / rgb.width() as f64).round() as u32).max(1);
    ::image::imageops::resize(
        &rgb,
        THUMB_WIDTH,
        h,
        ::image::imageops::FilterType::Triangle,
    )
}

/// A file name safe for a URL and any file system.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Report {
    pub fn new(dir: &Path, title: &str) -> Self {
        Self {
            dir: dir.to_path_buf(),
            title: title.to_string(),
            sections: Vec::new(),
            images: 0,
        }
    }

    /// Writes `img` as a PNG thumbnail under `report_files/` and returns its relative path.
    pub fn add_image(&mut self, stem: &str, img: &RgbImage) -> Result<String, HtmlError> {
        let files = self.dir.join(FILES_DIR);
        fsutil::ensure_dir(&files)?;
        self.images += 1;
        let name = format!("{:04}_{}.png", self.images, slug(stem));
        let path = files.join(&name);
        let thumb = thumbnail(img);
        let mut bytes = Vec::new();
        thumb
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                ::image::ImageFormat::Png,
            )
            .map_err(|e| HtmlError::Encode {
                path: path.clone(),
                message: e.to_string(),
            })?;
        fsutil::write_atomic(&path, &bytes)?;
        Ok(format!("{FILES_DIR}/{name}"))
    }

    pub fn text(&mut self, paragraph: &str) {
        self.sections.push(Section::Text(paragraph.to_string()));
    }

    pub fn table(&mut self, title: &str, header: &[&str], rows: Vec<Vec<String>>) {
        self.sections.push(Section::Table {
            title: title.to_string(),
            header: header.iter().map(|s| s.to_string()).collect(),
            rows,
        });
    }

    /// The per-stage timing breakdown, with each stage's share of the total.
    pub fn timings(&mut self, timings: &[StageTiming]) {
        let total: f64 = timings.iter().map(|t| t.seconds).sum();
        let rows = timings
            .iter()
            .map(|t| {
                vec![
                    t.stage.clone(),
                    format!("{:.2}", t.seconds),
                    format!("{:.1} %", 100.0 * t.seconds / total.max(1e-9)),
                ]
            })
            .chain(std::iter::once(vec![
                "total".into(),
                format!("{total:.2}"),
                "100 %".into(),
            ]))
            .collect();
        self.table("Time per stage", &["stage", "seconds", "share"], rows);
    }

    /// One line plot per series against a shared x label (e.g. "step").
    pub fn plots(
        &mut self,
        title: &str,
        x_label: &str,
        series: &[Series],
    ) -> Result<(), HtmlError> {
        let svgs = series
            .iter()
            .filter(|s| !s.points.is_empty())
            .map(|s| super::plot::line_svg(&s.name, x_label, &s.points))
            .collect::<Result<Vec<_>, _>>()?;
        if !svgs.is_empty() {
            self.sections.push(Section::Plots {
                title: title.to_string(),
                svgs,
            });
        }
        Ok(())
    }

    /// A grid: one row per item, one image per column (`None` leaves a cell empty).
    pub fn grid(
        &mut self,
        title: &str,
        columns: &[&str],
        rows: Vec<(String, Vec<Option<RgbImage>>)>,
    ) -> Result<(), HtmlError> {
        let mut out = Vec::with_capacity(rows.len());
        for (label, images) in rows {
            let mut cells = Vec::with_capacity(images.len());
            for (c, img) in images.iter().enumerate() {
                cells.push(match img {
                    Some(img) => {
                        let col = columns.get(c).copied().unwrap_or("image");
                        self.add_image(&format!("{label}_{col}"), img)?
                    }
                    None => String::new(),
                });
            }
            out.push((label, cells));
        }
        self.sections.push(Section::Grid {
            title: title.to_string(),
            columns: columns.iter().map(|s| s.to_string()).collect(),
            rows: out,
        });
        Ok(())
    }

    /// An animated GIF of `frames` (in order), looping, at `fps`.
    pub fn animation(
        &mut self,
        title: &str,
        frames: &[RgbImage],
        fps: u32,
    ) -> Result<(), HtmlError> {
        if frames.is_empty() {
            return Ok(());
        }
        let files = self.dir.join(FILES_DIR);
        fsutil::ensure_dir(&files)?;
        write_gif(&files.join("path.gif"), frames, fps)?;
        self.sections.push(Section::Animation {
            title: title.to_string(),
            path: format!("{FILES_DIR}/path.gif"),
            frames: frames.len(),
        });
        Ok(())
    }

    /// An MP4 video (HTML5 `<video>`, looping, muted so browsers let it play by itself), linked
    /// where it lies rather than copied: a video lives in the run's folder beside the page.
    pub fn video(&mut self, title: &str, video: &Path, caption: &str) {
        let src = video
            .strip_prefix(&self.dir)
            .unwrap_or(video)
            .to_string_lossy()
            .replace('\\', "/");
        self.sections.push(Section::Video {
            title: title.to_string(),
            src,
            caption: caption.to_string(),
        });
    }

    /// The page as HTML text.
    pub fn html(&self) -> String {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
             <meta name=\"viewport\" content=\"width=device-width\"><title>{t}</title>\n<style>\
             body{{font-family:sans-serif;margin:1.5em;color:#222;background:#fafafa}}\
             h1{{font-size:1.5em}} h2{{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}}\
             table{{border-collapse:collapse;margin:.5em 0}} td,th{{border:1px solid #ccc;padding:.25em .6em;text-align:right}}\
             th{{background:#eee}} td:first-child,th:first-child{{text-align:left}}\
             .grid td{{text-align:center;vertical-align:top;font-size:.85em}} .grid img{{max-width:{w}px;display:block}}\
             .plots{{display:flex;flex-wrap:wrap;gap:1em}} .note{{color:#555}}\
             </style></head>\n<body>\n<h1>{t}</h1>\n",
            t = escape(&self.title),
            w = THUMB_WIDTH
        );
        for s in &self.sections {
            match s {
                Section::Text(p) => {
                    let _ = writeln!(h, "<p class=\"note\">{}</p>", escape(p));
                }
                Section::Table {
                    title,
                    header,
                    rows,
                } => {
                    let _ = writeln!(h, "<h2>{}</h2>\n<table><tr>", escape(title));
                    for c in header {
                        let _ = write!(h, "<th>{}</th>", escape(c));
                    }
                    h.push_str("</tr>\n");
                    for r in rows {
                        h.push_str("<tr>");
                        for c in r {
                            let _ = write!(h, "<td>{}</td>", escape(c));
                        }
                        h.push_str("</tr>\n");
                    }
                    h.push_str("</table>\n");
                }
                Section::Plots { title, svgs } => {
                    let _ = writeln!(h, "<h2>{}</h2>\n<div class=\"plots\">", escape(title));
                    for svg in svgs {
                        // plotters writes a complete <svg> element; inline it as is.
                        let start = svg.find("<svg").unwrap_or(0);
                        h.push_str(&svg[start..]);
                        h.push('\n');
                    }
                    h.push_str("</div>\n");
                }
                Section::Grid {
                    title,
                    columns,
                    rows,
                } => {
                    let _ = writeln!(
                        h,
                        "<h2>{}</h2>\n<table class=\"grid\"><tr><th>view</th>",
                        escape(title)
                    );
                    for c in columns {
                        let _ = write!(h, "<th>{}</th>", escape(c));
                    }
                    h.push_str("</tr>\n");
                    for (label, cells) in rows {
                        let _ = write!(h, "<tr><td>{}</td>", escape(label));
                        for (c, src) in cells.iter().enumerate() {
                            if src.is_empty() {
                                h.push_str("<td></td>");
                            } else {
                                let alt = format!("{label} {}", columns.get(c).map_or("", |s| s));
                                let _ = write!(
                                    h,
                                    "<td><img src=\"{}\" alt=\"{}\" loading=\"eager\"></td>",
                                    escape(src),
                                    escape(&alt)
                                );
                            }
                        }
                        h.push_str("</tr>\n");
                    }
                    h.push_str("</table>\n");
                }
                Section::Animation {
                    title,
                    path,
                    frames,
                } => {
                    let _ = writeln!(
                        h,
                        "<h2>{}</h2>\n<p><img src=\"{}\" alt=\"camera path, {frames} frames\"></p>",
                        escape(title),
                        escape(path)
                    );
                }
                Section::Video {
                    title,
                    src,
                    caption,
                } => {
                    let _ = writeln!(
                        h,
                        "<h2>{}</h2>\n<p><video src=\"{}\" controls loop muted autoplay playsinline \
                         style=\"max-width:100%\"></video><br><span class=\"note\">{} \
                         (<a href=\"{}\">{}</a>)</span></p>",
                        escape(title),
                        escape(src),
                        escape(caption),
                        escape(src),
                        escape(src)
                    );
                }
            }
        }
        let _ = writeln!(
            h,
            "<p class=\"note\">homer {} — generated offline; images under {FILES_DIR}/.</p>\n\
             <script>window.addEventListener('load',function(){{var im=document.images,ok=0;\
             for(var i=0;i<im.length;i++){{if(im[i].complete&&im[i].naturalWidth>0)ok++;}}\
             document.body.setAttribute('data-images',ok+'/'+im.length);}});</script>\n</body></html>",
            env!("CARGO_PKG_VERSION")
        );
        h
    }

    /// Writes `dir/report.html` (atomically) and returns its path.
    pub fn write(&self) -> Result<PathBuf, HtmlError> {
        fsutil::ensure_dir(&self.dir)?;
        let path = self.dir.join("report.html");
        fsutil::write_atomic(&path, self.html().as_bytes())?;
        Ok(path)
    }
}

/// Writes `frames` as an infinitely looping GIF (thumbnail size) at `path`, atomically.
pub fn write_gif(path: &Path, frames: &[RgbImage], fps: u32) -> Result<(), HtmlError> {
    let bytes = gif_bytes(frames, fps).map_err(|message| HtmlError::Encode {
        path: path.to_path_buf(),
        message,
    })?;
    fsutil::write_atomic(path, &bytes)?;
    Ok(())
}

/// An infinitely looping GIF of the frames (thumbnail size, the image crate's encoder).
fn gif_bytes(frames: &[RgbImage], fps: u32) -> Result<Vec<u8>, String> {
    use ::image::codecs::gif::{GifEncoder, Repeat};
    use ::image::{Delay, Frame};
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| e.to_string())?;
        let delay = Delay::from_numer_denom_ms(1000, fps.max(1));
        for f in frames {
            let rgba = ::image::DynamicImage::ImageRgb8(thumbnail(f)).to_rgba8();
            enc.encode_frame(Frame::from_parts(rgba, 0, 0, delay))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_writes_its_images_and_escapes_text() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Report::new(dir.path(), "a <test> & more");
        let img = RgbImage::from_fn(500, 100, |x, _| ::image::Rgb([x as f32 / 500.0, 0.2, 0.3]));
        let mask = Mask::from_fn(500, 100, |x, y| x > 100 && x < 200 && y > 20 && y < 80);
        let overlay = mask_overlay(&img, &mask);
        assert_eq!(
            overlay.get_pixel(150, 50).0[0],
            0.5 * img.get_pixel(150, 50).0[0] + 0.5
        );
        assert_eq!(overlay.get_pixel(300, 50), img.get_pixel(300, 50));
        r.grid(
            "views",
            &["input", "overlay"],
            vec![("v/1".into(), vec![Some(img.clone()), Some(overlay)])],
        )
        .unwrap();
        r.plots(
            "curves",
            "step",
            &[Series {
                name: "loss".into(),
                points: (0..10)
                    .map(|i| (i as f64, 1.0 / (1.0 + i as f64)))
                    .collect(),
            }],
        )
        .unwrap();
        r.animation("path", &[img.clone(), img], 8).unwrap();
        r.video(
            "a <video>",
            &dir.path().join("renders").join("path.mp4"),
            "60 frames",
        );
        let path = r.write().unwrap();
        let html = std::fs::read_to_string(&path).unwrap();
        assert!(html.contains("a &lt;test&gt; &amp; more"));
        assert!(html.contains("<svg") && html.contains("report_files/path.gif"));
        assert!(
            html.contains("<video src=\"renders/path.mp4\"") && html.contains("a &lt;video&gt;"),
            "{html}"
        );
        let srcs: Vec<&str> = html
            .split("<img src=\"")
            .skip(1)
            .map(|s| &s[..s.find('"').unwrap()])
            .collect();
        assert_eq!(srcs.len(), 3);
        for s in srcs {
            let file = dir.path().join(s);
            let decoded = ::image::open(&file).unwrap();
            assert!(decoded.width() > 0 && decoded.width() <= THUMB_WIDTH, "{s}");
        }
    }
}
