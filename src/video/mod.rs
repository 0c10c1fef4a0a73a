//! Video files of rendered frames: H.264 in MP4, encoded in-process, for camera paths
//! (`homer render --video`, `renders/path.mp4`) and the side-by-side `before_after.mp4`.
//!
//! The encoder is Cisco's OpenH264 (the `openh264` crate, built from source: no library to
//! install, BSD-2-Clause), constrained-baseline profile, a held quantiser, frame skipping off
//! (every frame given is a frame in the file: a video's frame count is its path's). The container
//! is `mp4`'s own small writer. Frames are converted to 8-bit BT.601 limited-range 4:2:0, the
//! signalling every player assumes without being told, and it is also written into the stream's
//! VUI. 4:2:0 needs even sizes: an odd width or height is padded by repeating the last column or
//! row (never refused, never resized), so the video is one pixel wider or taller than the frames;
//! sides under 16 pixels, which OpenH264 refuses, are padded the same way to 16. [`VideoWriter`] opens its temporary file when it is created, so an unwritable path fails
//! before any frame is rendered, and renames it into place only when [`VideoWriter::finish`]
//! succeeds: an error or an interrupted run leaves no partial video under the final name.

pub mod mp4;

use std::path::{Path, PathBuf};
use std::time::Instant;

use openh264::OpenH264API;
use openh264::encoder::{
    Complexity, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange,
    RateControlMode, UsageType, VuiConfig,
};
use openh264::formats::{RgbSliceU8, YUVBuffer};

use crate::image::RgbImage;
use crate::image::io::to_rgb8;

/// Frames a second of a camera-path video unless told otherwise (nerfstudio's and gsplat's).
pub const DEFAULT_FPS: f64 = 30.0;

/// The largest frame OpenH264 encodes (level 5.2).
const MAX_SIDE: u32 = 3840;
const MAX_SHORT_SIDE: u32 = 2160;

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("cannot write the video {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the video {path} needs a frame rate above 0 and at most 240, not {fps}")]
    Fps { path: PathBuf, fps: f64 },
    #[error("the video {path} has no frames")]
    Empty { path: PathBuf },
    #[error(
        "frame {index} of the video {path} is {w}×{h}, the first frame {w0}×{h0}: a video has one size"
    )]
    SizeChange {
        path: PathBuf,
        index: usize,
        w: u32,
        h: u32,
        w0: u32,
        h0: u32,
    },
    #[error(
        "frame {w}×{h} of the video {path} is larger than H.264 level 5.2 takes ({MAX_SIDE}×{MAX_SHORT_SIDE})"
    )]
    TooLarge { path: PathBuf, w: u32, h: u32 },
    #[error("the H.264 encoder failed on frame {index} of {path}: {message}")]
    Encode {
        path: PathBuf,
        index: usize,
        message: String,
    },
}

/// What a finished video holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct VideoInfo {
    pub path: PathBuf,
    pub frames: usize,
    /// Coded size (the frames' size rounded up to even numbers).
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub bytes: u64,
    /// Time spent converting and encoding (not rendering), in seconds.
    pub encode_seconds: f64,
}

/// An MP4 being written: frames are encoded as they come, the file is written at [`finish`].
///
/// [`finish`]: VideoWriter::finish
pub struct VideoWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::fs::File>,
    fps: f64,
    encoder: Option<Encoder>,
    /// The frames' size and the coded (even) size.
    size: Option<((u32, u32), (u32, u32))>,
    track: mp4::Track,
    encode_seconds: f64,
}

impl VideoWriter {
    /// Starts a video at `path` at `fps` frames a second; its temporary file is created now.
    pub fn create(path: &Path, fps: f64) -> Result<Self, VideoError> {
        if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
            return Err(VideoError::Fps {
                path: path.to_path_buf(),
                fps,
            });
        }
        let io = |source| VideoError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let tmp = crate::fsutil::temp_path_for(path);
        let file = std::fs::File::create(&tmp).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(file),
            fps,
            encoder: None,
            size: None,
            track: mp4::Track {
                frame_duration: mp4::Track::frame_duration_for(fps),
                ..mp4::Track::default()
            },
            encode_seconds: 0.0,
        })
    }

    /// The destination path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames encoded so far.
    pub fn frames(&self) -> usize {
        self.track.samples.len()
    }

    /// Encodes one frame (linear RGB in [0, 1], as homer's images are; clamped).
    pub fn push(&mut self, frame: &RgbImage) -> Result<(), VideoError> {
        self.push_rgb8(&to_rgb8(frame))
    }

    /// Encodes one 8-bit frame.
    pub fn push_rgb8(&mut self, frame: &::image::RgbImage) -> Result<(), VideoError> {
        let start = Instant::now();
        let index = self.track.samples.len();
        let (w, h) = frame.dimensions();
        let (_, (cw, ch)) = match self.size {
            Some((first, coded)) => {
                if first != (w, h) {
                    return Err(VideoError::SizeChange {
                        path: self.path.clone(),
                        index,
                        w,
                        h,
                        w0: first.0,
                        h0: first.1,
                    });
                }
                (first, coded)
            }
            None => {
                let coded = (coded_side(w), coded_side(h));
                if coded.0.max(coded.1) > MAX_SIDE || coded.0.min(coded.1) > MAX_SHORT_SIDE {
                    return Err(VideoError::TooLarge {
                        path: self.path.clone(),
                        w,
                        h,
                    });
                }
                self.size = Some(((w, h), coded));
                self.track.width = coded.0 as u16;
                self.track.height = coded.1 as u16;
                ((w, h), coded)
            }
        };
        let rgb = pad_even(frame, cw, ch);
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (cw as usize, ch as usize)));
        let encode_error = |message: String| VideoError::Encode {
            path: self.path.clone(),
            index,
            message,
        };
        if self.encoder.is_none() {
            self.encoder = Some(new_encoder(self.fps).map_err(|e| encode_error(e.to_string()))?);
        }
        let Some(encoder) = self.encoder.as_mut() else {
            unreachable!("the encoder was just created");
        };
        let stream = encoder
            .encode(&yuv)
            .map_err(|e| encode_error(e.to_string()))?;
        let frame_type = stream.frame_type();
        let mut sample = Vec::new();
        for l in 0..stream.num_layers() {
            let Some(layer) = stream.layer(l) else {
                continue;
            };
            for k in 0..layer.nal_count() {
                let Some(nal) = layer.nal_unit(k) else {
                    continue;
                };
                let payload = strip_start_code(nal);
                match payload.first().map(|b| b & 0x1f) {
                    // Parameter sets go into `avcC` (the first ones; OpenH264 keeps their ids).
                    Some(7) if self.track.sps.is_empty() => self.track.sps = payload.to_vec(),
                    Some(8) if self.track.pps.is_empty() => self.track.pps = payload.to_vec(),
                    Some(7 | 8) => {}
                    Some(_) => {
                        sample.extend_from_slice(&(payload.len() as u32).to_be_bytes());
                        sample.extend_from_slice(payload);
                    }
                    None => {}
                }
            }
        }
        if sample.is_empty() || matches!(frame_type, FrameType::Skip | FrameType::Invalid) {
            return Err(encode_error(format!(
                "no picture came out (frame type {frame_type:?})"
            )));
        }
        self.track.samples.push(sample);
        self.track
            .sync
            .push(matches!(frame_type, FrameType::IDR | FrameType::I));
        self.encode_seconds += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Writes the MP4 and renames it to its final name.
    pub fn finish(mut self) -> Result<VideoInfo, VideoError> {
        let io = |path: &Path, source| VideoError::Io {
            path: path.to_path_buf(),
            source,
        };
        if self.track.samples.is_empty() {
            return Err(VideoError::Empty {
                path: self.path.clone(),
            });
        }
        let Some(file) = self.file.take() else {
            unreachable!("the file is only taken here");
        };
        let mut out = std::io::BufWriter::new(file);
        mp4::write(&self.track, &mut out).map_err(|e| io(&self.path, e))?;
        let file = out
            .into_inner()
            .map_err(|e| io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| io(&self.path, e))?;
        let bytes = file.metadata().map_err(|e| io(&self.path, e))?.len();
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(|e| io(&self.path, e))?;
        let (w, h) = (u32::from(self.track.width), u32::from(self.track.height));
        Ok(VideoInfo {
            path: self.path.clone(),
            frames: self.track.samples.len(),
            width: w,
            height: h,
            fps: self.fps,
            bytes,
            encode_seconds: self.encode_seconds,
        })
    }
}

impl Drop for VideoWriter {
    /// An unfinished video leaves nothing behind (finish renamed the file, or it is removed).
    fn drop(&mut self) {
        if self.tmp.exists() {
            self.file = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `frames` as one video (see [`VideoWriter`]).
pub fn write_video(path: &Path, frames: &[RgbImage], fps: f64) -> Result<VideoInfo, VideoError> {
    let mut writer = VideoWriter::create(path, fps)?;
    for f in frames {
        writer.push(f)?;
    }
    writer.finish()
}

/// Two frames side by side (`left` | `right`, same height), for before/after videos.
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    let h = left.height().max(right.height());
    RgbImage::from_fn(left.width() + right.width(), h, |x, y| {
        let (img, x) = if x < left.width() {
            (left, x)
        } else {
            (right, x - left.width())
        };
        if y < img.height() {
            *img.get_pixel(x, y)
        } else {
            ::image::Rgb([0.0, 0.0, 0.0])
        }
    })
}

/// The encoder's settings: no rate control, quantiser held between 20 and 26 (about what x264's
/// default quality gives; a bit rate target would need frame skipping, which would drop frames),
/// an IDR frame every two seconds so a player can seek. OpenH264's real-time camera usage is the
/// one its validation accepts with these settings (the non-real-time one is refused).
fn new_encoder(fps: f64) -> Result<Encoder, openh264::Error> {
    let config = EncoderConfig::new()
        .usage_type(UsageType::CameraVideoRealTime)
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(20, 26))
        .max_frame_rate(FrameRate::from_hz(fps as f32))
        .skip_frames(false)
        .complexity(Complexity::Medium)
        .intra_frame_period(IntraFramePeriod::from_num_frames(
            (2.0 * fps).round().max(1.0) as u32,
        ))
        .vui(VuiConfig::bt601());
    Encoder::with_api_config(OpenH264API::from_source(), config)
}

/// OpenH264 refuses frames under 16 pixels a side.
const MIN_SIDE: u32 = 16;

/// The coded length of a side of `n` pixels: even (4:2:0), at least [`MIN_SIDE`].
fn coded_side(n: u32) -> u32 {
    n.max(MIN_SIDE).next_multiple_of(2)
}

/// `frame`'s 8-bit RGB bytes at `cw`×`ch` (one more column or row for an odd size, up to 16 for
/// a tiny one), the last column and row repeated into the padding.
fn pad_even(frame: &::image::RgbImage, cw: u32, ch: u32) -> Vec<u8> {
    let (w, h) = frame.dimensions();
    if (w, h) == (cw, ch) {
        return frame.as_raw().clone();
    }
    let (w, h, cw, ch) = (w as usize, h as usize, cw as usize, ch as usize);
    let raw = frame.as_raw();
    let mut out = Vec::with_capacity(cw * ch * 3);
    for y in 0..ch {
        let row = &raw[y.min(h - 1) * w * 3..][..w * 3];
        out.extend_from_slice(row);
        for _ in w..cw {
            out.extend_from_slice(&row[(w - 1) * 3..]);
        }
    }
    out
}

/// A NAL unit without its Annex B start code (3 or 4 bytes).
fn strip_start_code(nal: &[u8]) -> &[u8] {
    if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else if nal.starts_with(&[0, 0, 1]) {
        &nal[3..]
    } else {
        nal
    }
}

/// The independent reader of the tests (ffprobe/ffmpeg), shared with the integration tests.
#[cfg(test)]
#[path = "../../tests/video_util/mod.rs"]
mod probe;

#[cfg(test)]
mod tests;
