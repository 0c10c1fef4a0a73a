//! The tests' independent reader of homer's videos: Debian's ffprobe and ffmpeg (FFmpeg's own
//! H.264 decoder and MP4 demuxer, nothing of homer's). Set-up installs them; without them a test
//! skips with a message, except where `HOMER_REQUIRE_FFMPEG` is set (scripts/test.sh, hence CI),
//! where their absence fails the test.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

/// What ffprobe reads from a video's first video stream.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    pub codec: String,
    pub width: u32,
    pub height: u32,
    /// `r_frame_rate`, e.g. 30.0 for "30/1".
    pub fps: f64,
    /// Frames decoded (`-count_frames`), not the container's claim.
    pub frames: usize,
    pub format: String,
}

/// Whether `tool` runs; panics under `HOMER_REQUIRE_FFMPEG` when it does not.
fn available(tool: &str) -> bool {
    let ok = Command::new(tool)
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("HOMER_REQUIRE_FFMPEG").is_none(),
            "HOMER_REQUIRE_FFMPEG is set but {tool} does not run (scripts/setup.sh installs \
             Debian's ffmpeg)"
        );
        eprintln!(
            "skipping the independent video check: {tool} is not installed (apt-get install ffmpeg)"
        );
    }
    ok
}

/// ffprobe's reading of `path`, or `None` when ffprobe is not installed.
pub fn probe(path: &Path) -> Option<Probe> {
    if !available("ffprobe") {
        return None;
    }
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=codec_name,width,height,r_frame_rate,nb_read_frames:format=format_name",
            "-of",
            "json",
        ])
        .arg(path)
        .output()
        .expect("ffprobe runs");
    assert!(
        out.status.success() && out.stderr.is_empty(),
        "ffprobe on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("ffprobe writes JSON");
    let s = &v["streams"][0];
    let rate = s["r_frame_rate"].as_str().unwrap_or("0/1");
    let (num, den) = rate.split_once('/').unwrap_or((rate, "1"));
    Some(Probe {
        codec: s["codec_name"].as_str().unwrap_or_default().to_string(),
        width: s["width"].as_u64().unwrap_or(0) as u32,
        height: s["height"].as_u64().unwrap_or(0) as u32,
        fps: num.parse::<f64>().unwrap_or(0.0) / den.parse::<f64>().unwrap_or(1.0),
        frames: s["nb_read_frames"]
            .as_str()
            .and_then(|n| n.parse().ok())
            .unwrap_or(0),
        format: v["format"]["format_name"]
            .as_str()
            .unwrap_or_default()
            .to_string(),
    })
}

/// Every frame of `path` decoded by ffmpeg to 8-bit RGB, or `None` when ffmpeg is not installed.
pub fn decode(path: &Path) -> Option<Vec<image::RgbImage>> {
    let p = probe(path)?;
    if !available("ffmpeg") {
        return None;
    }
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg runs");
    assert!(
        out.status.success(),
        "ffmpeg on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let frame = (p.width * p.height * 3) as usize;
    assert!(
        frame > 0 && out.stdout.len().is_multiple_of(frame),
        "ffmpeg's output is not whole frames"
    );
    Some(
        out.stdout
            .chunks(frame)
            .map(|c| image::RgbImage::from_raw(p.width, p.height, c.to_vec()).expect("frame size"))
            .collect(),
    )
}

/// Mean absolute difference (0–255) between `a` and `b` over `b`'s size (`a` may be padded).
pub fn mean_abs_diff(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    let mut sum = 0.0;
    for (x, y, p) in b.enumerate_pixels() {
        let q = a.get_pixel(x, y);
        for c in 0..3 {
            sum += (f64::from(p.0[c]) - f64::from(q.0[c])).abs();
        }
    }
    sum / f64::from(b.width() * b.height() * 3)
}
