//! A minimal MP4 (ISO/IEC 14496-12 and -15) writer for one H.264 video track, and the few
//! boxes it needs: `ftyp`, `moov` (one `trak` with `avc1`/`avcC`, one chunk, a constant frame
//! duration) and `mdat`.
//!
//! Written here rather than taken from a crate: the boxes for one constant-rate track without
//! B-frames are a few hundred lines, the `mp4` crate's last release is from 2023, and the others
//! seen (`muxide`, `mp4e`) are young one-person projects. `moov` goes before `mdat` ("fast
//! start"), so a browser's `<video>` can start playing before the whole file has arrived; the
//! samples are all in memory anyway (tens of kilobytes a frame), so the chunk offset is known
//! when `moov` is written. Baseline-profile streams (what OpenH264 writes) have no B-frames, so
//! decode order is presentation order and no `ctts` box is needed.

use std::io::{self, Write};

/// Time units per second of the track: 90 kHz, the video clock of MPEG, divides the common rates
/// (24, 25, 30, 50, 60 fps) exactly and 29.97 fps to within 1 in 3000.
pub const TIMESCALE: u32 = 90_000;

/// One H.264 track: its parameter sets and its samples (frames) in decode order.
#[derive(Clone, Debug, Default)]
pub struct Track {
    /// Coded size in pixels (even numbers for 4:2:0).
    pub width: u16,
    pub height: u16,
    /// Duration of every frame in [`TIMESCALE`] units.
    pub frame_duration: u32,
    /// The sequence parameter set, without start code.
    pub sps: Vec<u8>,
    /// The picture parameter set, without start code.
    pub pps: Vec<u8>,
    /// Each frame's NAL units, each prefixed with its 4-byte big-endian length (AVCC form).
    pub samples: Vec<Vec<u8>>,
    /// Whether each sample is an IDR frame (a point a player can seek to).
    pub sync: Vec<bool>,
}

impl Track {
    /// The frame duration for `fps` frames a second.
    pub fn frame_duration_for(fps: f64) -> u32 {
        (f64::from(TIMESCALE) / fps).round().max(1.0) as u32
    }
}

/// A box: 4-byte size, 4-byte type, the body.
fn boxed(kind: &[u8; 4], body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&((body.len() + 8) as u32).to_be_bytes());
    out.extend_from_slice(kind);
    out.extend_from_slice(body);
    out
}

/// A full box: a box whose body starts with a version byte and 24 bits of flags.
fn full_box(kind: &[u8; 4], version: u8, flags: u32, body: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(body.len() + 4);
    b.push(version);
    b.extend_from_slice(&flags.to_be_bytes()[1..]);
    b.extend_from_slice(body);
    boxed(kind, &b)
}

/// Big-endian field writer for box bodies.
#[derive(Default)]
struct Body(Vec<u8>);

impl Body {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_be_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_be_bytes());
        self
    }
    fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.0.extend_from_slice(v);
        self
    }
    fn zeros(&mut self, n: usize) -> &mut Self {
        self.0.resize(self.0.len() + n, 0);
        self
    }
    /// The identity transformation matrix of `mvhd` and `tkhd` (16.16 and 2.30 fixed point).
    fn unity_matrix(&mut self) -> &mut Self {
        for v in [0x0001_0000, 0, 0, 0, 0x0001_0000, 0, 0, 0, 0x4000_0000u32] {
            self.u32(v);
        }
        self
    }
}

/// The `ftyp` box: ISO base media with H.264 (`avc1`), readable as MP4 version 1 and 2.
fn ftyp() -> Vec<u8> {
    let mut b = Body::default();
    b.bytes(b"isom").u32(0x200);
    for brand in [b"isom", b"iso2", b"avc1", b"mp41"] {
        b.bytes(brand);
    }
    boxed(b"ftyp", &b.0)
}

/// The `moov` box for `track` whose sample data starts at byte `data_offset` of the file.
fn moov(track: &Track, data_offset: u32) -> io::Result<Vec<u8>> {
    let n = u32::try_from(track.samples.len()).map_err(|_| too_large("frames"))?;
    let duration = u64::from(n) * u64::from(track.frame_duration);
    let duration = u32::try_from(duration).map_err(|_| too_large("duration"))?;
    // Movie and track headers use the track's timescale too, so no rounding happens between them.
    let mut mvhd = Body::default();
    mvhd.u32(0).u32(0).u32(TIMESCALE).u32(duration);
    mvhd.u32(0x0001_0000)
        .u16(0x0100)
        .zeros(10)
        .unity_matrix()
        .zeros(24)
        .u32(2);
    let mvhd = full_box(b"mvhd", 0, 0, &mvhd.0);

    let mut tkhd = Body::default();
    tkhd.u32(0).u32(0).u32(1).u32(0).u32(duration).zeros(8);
    tkhd.u16(0).u16(0).u16(0).u16(0).unity_matrix();
    tkhd.u32(u32::from(track.width) << 16)
        .u32(u32::from(track.height) << 16);
    // Flags: enabled, in the movie, in the preview.
    let tkhd = full_box(b"tkhd", 0, 0x7, &tkhd.0);

    let mut mdhd = Body::default();
    // Language "und" packed as three 5-bit letters.
    mdhd.u32(0)
        .u32(0)
        .u32(TIMESCALE)
        .u32(duration)
        .u16(0x55c4)
        .u16(0);
    let mdhd = full_box(b"mdhd", 0, 0, &mdhd.0);
    let mut hdlr = Body::default();
    hdlr.u32(0)
        .bytes(b"vide")
        .zeros(12)
        .bytes(b"VideoHandler\0");
    let hdlr = full_box(b"hdlr", 0, 0, &hdlr.0);

    let vmhd = full_box(b"vmhd", 0, 1, &[0; 8]);
    let url = full_box(b"url ", 0, 1, &[]);
    let mut dref = Body::default();
    dref.u32(1).bytes(&url);
    let dinf = boxed(b"dinf", &full_box(b"dref", 0, 0, &dref.0));
    let stbl = stbl(track, n, data_offset)?;
    let minf = boxed(b"minf", &[vmhd, dinf, stbl].concat());
    let mdia = boxed(b"mdia", &[mdhd, hdlr, minf].concat());
    let trak = boxed(b"trak", &[tkhd, mdia].concat());
    Ok(boxed(b"moov", &[mvhd, trak].concat()))
}

/// The sample table: description (`avc1` + `avcC`), times, sync samples, one chunk, sizes.
fn stbl(track: &Track, n: u32, data_offset: u32) -> io::Result<Vec<u8>> {
    if track.sps.len() < 4 || track.pps.is_empty() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the H.264 stream has no sequence or picture parameter set",
        ));
    }
    let mut avcc = Body::default();
    // Version 1; profile, compatibility and level copied from the SPS; 4-byte NAL lengths; one
    // SPS and one PPS.
    avcc.u8(1)
        .u8(track.sps[1])
        .u8(track.sps[2])
        .u8(track.sps[3]);
    avcc.u8(0xff)
        .u8(0xe1)
        .u16(track.sps.len() as u16)
        .bytes(&track.sps);
    avcc.u8(1).u16(track.pps.len() as u16).bytes(&track.pps);
    let avcc = boxed(b"avcC", &avcc.0);
    let mut avc1 = Body::default();
    avc1.zeros(6)
        .u16(1)
        .zeros(16)
        .u16(track.width)
        .u16(track.height);
    // 72 dpi, one frame per sample, no compressor name, 24-bit colour, no colour table.
    avc1.u32(0x0048_0000)
        .u32(0x0048_0000)
        .u32(0)
        .u16(1)
        .zeros(32)
        .u16(0x18)
        .u16(0xffff);
    avc1.bytes(&avcc);
    let mut stsd = Body::default();
    stsd.u32(1).bytes(&boxed(b"avc1", &avc1.0));
    let stsd = full_box(b"stsd", 0, 0, &stsd.0);

    let mut stts = Body::default();
    stts.u32(1).u32(n).u32(track.frame_duration);
    let stts = full_box(b"stts", 0, 0, &stts.0);
    let sync: Vec<u32> = (1..=n)
        .filter(|&i| track.sync.get(i as usize - 1).copied().unwrap_or(false))
        .collect();
    let mut stss = Body::default();
    stss.u32(sync.len() as u32);
    for s in &sync {
        stss.u32(*s);
    }
    let stss = full_box(b"stss", 0, 0, &stss.0);
    let mut stsc = Body::default();
    stsc.u32(1).u32(1).u32(n).u32(1);
    let stsc = full_box(b"stsc", 0, 0, &stsc.0);
    let mut stsz = Body::default();
    stsz.u32(0).u32(n);
    for s in &track.samples {
        stsz.u32(u32::try_from(s.len()).map_err(|_| too_large("frame"))?);
    }
    let stsz = full_box(b"stsz", 0, 0, &stsz.0);
    let mut stco = Body::default();
    stco.u32(1).u32(data_offset);
    let stco = full_box(b"stco", 0, 0, &stco.0);
    Ok(boxed(
        b"stbl",
        &[stsd, stts, stss, stsc, stsz, stco].concat(),
    ))
}

fn too_large(what: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("the video's {what} exceeds what a 32-bit MP4 box holds"),
    )
}

/// Writes `track` as a complete MP4 file to `out`.
pub fn write(track: &Track, out: &mut impl Write) -> io::Result<()> {
    if track.samples.len() != track.sync.len() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "every sample needs its sync flag",
        ));
    }
    let ftyp = ftyp();
    let data: usize = track.samples.iter().map(Vec::len).sum();
    let mdat_size = u32::try_from(data + 8).map_err(|_| too_large("data"))?;
    // The chunk offset does not change the size of `moov` (a fixed 32-bit field): measure it
    // with a placeholder, then write it with the real offset.
    let moov_len = moov(track, 0)?.len();
    let offset = u32::try_from(ftyp.len() + moov_len + 8).map_err(|_| too_large("data"))?;
    out.write_all(&ftyp)?;
    out.write_all(&moov(track, offset)?)?;
    out.write_all(&mdat_size.to_be_bytes())?;
    out.write_all(b"mdat")?;
    for s in &track.samples {
        out.write_all(s)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The boxes at the top of `bytes` (or of a box body): (type, body).
    fn children(bytes: &[u8]) -> Vec<([u8; 4], &[u8])> {
        let mut out = Vec::new();
        let mut i = 0;
        while i + 8 <= bytes.len() {
            let size = u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
            let kind: [u8; 4] = bytes[i + 4..i + 8].try_into().unwrap();
            assert!(
                size >= 8 && i + size <= bytes.len(),
                "box {kind:?} overruns"
            );
            out.push((kind, &bytes[i + 8..i + size]));
            i += size;
        }
        assert_eq!(i, bytes.len(), "trailing bytes after the boxes");
        out
    }

    fn find<'a>(bytes: &'a [u8], path: &[&[u8; 4]]) -> &'a [u8] {
        let mut cur = bytes;
        for (depth, kind) in path.iter().enumerate() {
            cur = children(cur)
                .into_iter()
                .find(|(k, _)| k == *kind)
                .unwrap_or_else(|| panic!("no {:?} at depth {depth}", kind))
                .1;
        }
        cur
    }

    fn be32(b: &[u8], at: usize) -> u32 {
        u32::from_be_bytes(b[at..at + 4].try_into().unwrap())
    }

    #[test]
    fn boxes_nest_and_the_chunk_offset_points_at_the_first_sample() {
        let track = Track {
            width: 64,
            height: 48,
            frame_duration: Track::frame_duration_for(30.0),
            sps: vec![0x67, 0x42, 0xc0, 0x1e, 0xaa],
            pps: vec![0x68, 0xce, 0x3c, 0x80],
            samples: vec![
                vec![0, 0, 0, 2, 0x65, 1],
                vec![0, 0, 0, 3, 0x41, 2, 3],
                vec![0, 0, 0, 1, 0x41],
            ],
            sync: vec![true, false, false],
        };
        let mut bytes = Vec::new();
        write(&track, &mut bytes).unwrap();
        let top: Vec<[u8; 4]> = children(&bytes).iter().map(|(k, _)| *k).collect();
        assert_eq!(top, [*b"ftyp", *b"moov", *b"mdat"]);
        let stbl = find(&bytes, &[b"moov", b"trak", b"mdia", b"minf", b"stbl"]);
        let stco = find(stbl, &[b"stco"]);
        let offset = be32(stco, 8) as usize;
        assert_eq!(&bytes[offset..offset + 6], &track.samples[0][..]);
        let stsz = find(stbl, &[b"stsz"]);
        assert_eq!((be32(stsz, 8), be32(stsz, 12), be32(stsz, 16)), (3, 6, 7));
        let stts = find(stbl, &[b"stts"]);
        assert_eq!((be32(stts, 8), be32(stts, 12)), (3, 3000));
        let stss = find(stbl, &[b"stss"]);
        assert_eq!((be32(stss, 4), be32(stss, 8)), (1, 1));
        let mdhd = find(&bytes, &[b"moov", b"trak", b"mdia", b"mdhd"]);
        assert_eq!((be32(mdhd, 12), be32(mdhd, 16)), (TIMESCALE, 9000));
        let tkhd = find(&bytes, &[b"moov", b"trak", b"tkhd"]);
        assert_eq!((be32(tkhd, 76) >> 16, be32(tkhd, 80) >> 16), (64, 48));
    }

    #[test]
    fn missing_parameter_sets_are_refused() {
        let track = Track {
            samples: vec![vec![0, 0, 0, 1, 0x65]],
            sync: vec![true],
            frame_duration: 3000,
            ..Track::default()
        };
        let err = write(&track, &mut Vec::new()).unwrap_err().to_string();
        assert!(err.contains("parameter set"), "{err}");
    }
}
