//! Tiny image files of the kinds cameras and tools write, made byte by byte for the loader's
//! tests: a JPEG carrying an EXIF orientation, and a CMYK JPEG (no encoder here writes one).
//! Built in the tests rather than committed so each byte's meaning is written down beside it.

use std::io::Cursor;

/// `img` as a JPEG with an EXIF APP1 segment whose only tag is Orientation (0x0112) = `value`
/// (1 upright … 6 = rotate 90° clockwise to view, 8 = 90° counter-clockwise).
pub fn jpeg_with_orientation(img: &::image::RgbImage, value: u16) -> Vec<u8> {
    let mut plain = Vec::new();
    ::image::codecs::jpeg::JpegEncoder::new_with_quality(Cursor::new(&mut plain), 95)
        .encode_image(img)
        .expect("encoding to memory");
    // TIFF header (big-endian "MM", magic 42, first IFD at offset 8), one IFD entry: tag
    // 0x0112, type 3 (SHORT), count 1, value left-aligned in the 4-byte field; no next IFD.
    let mut tiff = vec![
        b'M', b'M', 0, 42, 0, 0, 0, 8, 0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1,
    ];
    tiff.extend_from_slice(&value.to_be_bytes());
    tiff.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
    let mut app1 = b"Exif\0\0".to_vec();
    app1.extend_from_slice(&tiff);
    let mut out = plain[..2].to_vec(); // SOI
    out.extend_from_slice(&[0xFF, 0xE1]);
    out.extend_from_slice(&((app1.len() + 2) as u16).to_be_bytes());
    out.extend_from_slice(&app1);
    out.extend_from_slice(&plain[2..]);
    out
}

/// MSB-first bit writer with JPEG's byte stuffing (0xFF is followed by 0x00).
struct Bits {
    out: Vec<u8>,
    acc: u32,
    n: u32,
}

impl Bits {
    fn put(&mut self, value: u32, len: u32) {
        for i in (0..len).rev() {
            self.acc = (self.acc << 1) | ((value >> i) & 1);
            self.n += 1;
            if self.n == 8 {
                let byte = self.acc as u8;
                self.out.push(byte);
                if byte == 0xFF {
                    self.out.push(0);
                }
                self.acc = 0;
                self.n = 0;
            }
        }
    }

    fn finish(mut self) -> Vec<u8> {
        while self.n != 0 {
            self.put(1, 1);
        }
        self.out
    }
}

/// A baseline 8×8 JPEG of one flat colour with four components, C, M, Y, K as stored (Adobe's
/// convention, which decoders follow: 255 = no ink), with an Adobe APP14 marker saying "no
/// colour transform", as Photoshop writes CMYK.
pub fn cmyk_jpeg(cmyk: [u8; 4]) -> Vec<u8> {
    let mut out = vec![0xFF, 0xD8];
    let mut segment = |marker: u8, body: &[u8]| {
        out.extend_from_slice(&[0xFF, marker]);
        out.extend_from_slice(&((body.len() + 2) as u16).to_be_bytes());
        out.extend_from_slice(body);
    };
    segment(0xEE, b"Adobe\x00\x64\x00\x00\x00\x00\x00");
    // One quantisation table of ones: coefficients are stored as computed.
    let mut dqt = vec![0u8];
    dqt.extend_from_slice(&[1; 64]);
    segment(0xDB, &dqt);
    // 8 bits, 8×8, four components 1..4, no subsampling, table 0.
    let mut sof = vec![8, 0, 8, 0, 8, 4];
    for id in 1..=4 {
        sof.extend_from_slice(&[id, 0x11, 0]);
    }
    segment(0xC0, &sof);
    // DC table: categories 0..=11, all 4-bit codes, so category k's code is k.
    let mut dht = vec![0x00, 0, 0, 0, 12];
    dht.extend_from_slice(&[0; 12]);
    dht.extend(0..12u8);
    // AC table: end-of-block (0x00) and one filler symbol, 2-bit codes 00 and 01.
    dht.extend_from_slice(&[0x10, 0, 2]);
    dht.extend_from_slice(&[0; 14]);
    dht.extend_from_slice(&[0x00, 0x01]);
    segment(0xC4, &dht);
    segment(0xDA, &[4, 1, 0, 2, 0, 3, 0, 4, 0, 0, 63, 0]);
    let mut bits = Bits {
        out: Vec::new(),
        acc: 0,
        n: 0,
    };
    for v in cmyk {
        // A flat block's DC coefficient is 8 × (v − 128); the predictor starts at 0.
        let dc = 8 * (i32::from(v) - 128);
        let category = 32 - dc.unsigned_abs().leading_zeros();
        bits.put(category, 4);
        let raw = if dc >= 0 {
            dc
        } else {
            dc + (1 << category) - 1
        };
        bits.put(raw as u32, category);
        bits.put(0b00, 2); // end of block
    }
    out.extend_from_slice(&bits.finish());
    out.extend_from_slice(&[0xFF, 0xD9]);
    out
}
