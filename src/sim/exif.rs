//! A minimal EXIF block (TIFF structure, big-endian) for PNG `eXIf` chunks: Make, Model,
//! DateTimeOriginal and SubSecTimeOriginal (the exposure time to the millisecond).

/// One IFD entry: tag, type (2 = ASCII, 4 = LONG, 5 = RATIONAL), count, value bytes.
struct Entry {
    tag: u16,
    kind: u16,
    count: u32,
    data: Vec<u8>,
}

fn ascii(tag: u16, s: &str) -> Entry {
    let mut data = s.as_bytes().to_vec();
    data.push(0);
    Entry {
        tag,
        kind: 2,
        count: data.len() as u32,
        data,
    }
}

/// Serialises an IFD at `offset`; `next` is the offset of the following IFD (0: none).
/// Returns the IFD bytes followed by its out-of-line data.
fn ifd(entries: &mut [Entry], offset: u32) -> Vec<u8> {
    entries.sort_by_key(|e| e.tag);
    let n = entries.len() as u32;
    let mut data_off = offset + 2 + 12 * n + 4;
    let mut head = Vec::new();
    let mut tail = Vec::new();
    head.extend_from_slice(&(n as u16).to_be_bytes());
    for e in entries.iter() {
        head.extend_from_slice(&e.tag.to_be_bytes());
        head.extend_from_slice(&e.kind.to_be_bytes());
        head.extend_from_slice(&e.count.to_be_bytes());
        if e.data.len() <= 4 {
            let mut v = e.data.clone();
            v.resize(4, 0);
            head.extend_from_slice(&v);
        } else {
            head.extend_from_slice(&data_off.to_be_bytes());
            tail.extend_from_slice(&e.data);
            if tail.len() % 2 == 1 {
                tail.push(0);
            }
            data_off = offset + 2 + 12 * n + 4 + tail.len() as u32;
        }
    }
    head.extend_from_slice(&0u32.to_be_bytes());
    head.extend_from_slice(&tail);
    head
}

/// The EXIF (TIFF) bytes: `datetime` is `YYYY:MM:DD HH:MM:SS`, `subsec` the fraction digits
/// (e.g. `"125"` for .125 s); `focal_length_mm` is written as a rational when given.
#[must_use]
pub fn exif_bytes(
    datetime: &str,
    subsec: &str,
    model: &str,
    focal_length_mm: Option<f64>,
) -> Vec<u8> {
    // Layout: header (8) | IFD0 | Exif IFD.
    let mut ifd0 = vec![ascii(0x010F, "boresight simulator"), ascii(0x0110, model)];
    ifd0.push(Entry {
        tag: 0x8769,
        kind: 4,
        count: 1,
        data: vec![0; 4],
    });
    let ifd0_len = ifd(&mut ifd0, 8).len() as u32;
    let exif_off = 8 + ifd0_len;
    if let Some(e) = ifd0.iter_mut().find(|e| e.tag == 0x8769) {
        e.data = exif_off.to_be_bytes().to_vec();
    }
    let mut ex = vec![
        ascii(0x9003, datetime),
        ascii(0x9291, subsec),
        ascii(0x9004, datetime),
        ascii(0x9292, subsec),
    ];
    if let Some(f) = focal_length_mm {
        let num = (f * 1000.0).round().max(0.0) as u32;
        let mut d = num.to_be_bytes().to_vec();
        d.extend_from_slice(&1000u32.to_be_bytes());
        ex.push(Entry {
            tag: 0x920A,
            kind: 5,
            count: 1,
            data: d,
        });
    }
    let mut out = b"MM\x00\x2a".to_vec();
    out.extend_from_slice(&8u32.to_be_bytes());
    out.extend(ifd(&mut ifd0, 8));
    out.extend(ifd(&mut ex, exif_off));
    out
}
